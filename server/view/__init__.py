"""The 3D rig view: the viser scene fed from the ring (`rig_view`), what it draws
(`scene`: sizes, scales, colours, meshes) and its relay under the console's own port
(`viser_relay`)."""
