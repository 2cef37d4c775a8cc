// Starts Swagger UI on /docs (server/api/docs.py). A file of its own rather than an inline
// script: the console's Content-Security-Policy (script-src 'self') refuses inline scripts.
// The page names the OpenAPI document's URL in data-openapi-url; nothing leaves the console
// (no online validator, no CDN: swagger-ui-bundle.js is served from npm's swagger-ui-dist).
(() => {
  const root = document.getElementById("swagger-ui");
  window.ui = window.SwaggerUIBundle({
    url: root.dataset.openapiUrl,
    dom_id: "#swagger-ui",
    layout: "BaseLayout",
    deepLinking: true,
    showExtensions: true,
    showCommonExtensions: true,
    validatorUrl: null,
    presets: [window.SwaggerUIBundle.presets.apis],
  });
})();
