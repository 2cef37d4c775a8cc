"""The stops' receipts: numbered in order, the last STOP_RECEIPTS kept, each taken by the
loop when it says so; an asked stop is unbooked until its bookkeeping is done."""

from __future__ import annotations

from tribo.server.console.receipts import STOP_RECEIPTS, StopReceipts
from tribo.server.control.messages import StopReceived


def test_receipts_are_numbered_bounded_and_received():
    receipts = StopReceipts()
    sent = [receipts.sending(asked=False) for _ in range(STOP_RECEIPTS + 3)]
    assert [r["sequence"] for r in sent] == list(range(1, STOP_RECEIPTS + 4))
    listed = receipts.listed()
    assert [r["sequence"] for r in listed] == list(range(4, STOP_RECEIPTS + 4))  # oldest out
    receipts.received(StopReceived(sequence=10, received_s=sent[9]["sent_s"] + 0.003))
    receipts.received(StopReceived(sequence=2, received_s=1.0))  # dropped already: ignored
    got = {r["sequence"]: r["received_s"] for r in receipts.listed()}
    assert got[10] == sent[9]["sent_s"] + 0.003 and got[11] is None and 2 not in got
    assert len(got) == STOP_RECEIPTS


def test_an_asked_stop_is_unbooked_until_booked_or_unsent():
    receipts = StopReceipts()
    assert not receipts.unbooked()
    repeat = receipts.sending(asked=False)  # the console's own repeat: nothing follows
    assert not receipts.unbooked()
    first, second = receipts.sending(asked=True), receipts.sending(asked=True)
    assert receipts.unbooked()
    receipts.booked(first["sequence"])
    assert receipts.unbooked()
    receipts.unsent(second["sequence"])  # no control process took it: no receipt either
    assert not receipts.unbooked()
    assert [r["sequence"] for r in receipts.listed()] == [repeat["sequence"],
                                                          first["sequence"]]
