//! The web page `sphonic serve` answers at `/`, and the API document.
//!
//! The page is plain HTML, CSS and JavaScript compiled into the binary (no build step, no
//! network, no CDN): submit a scene (bundled, pasted or uploaded; checked first), the runs
//! with live state and progress, and a run's page with its probes plotted live from the
//! WebSocket, their spectrum, the diagnostics, the divergence diagnosis and the downloads.
//! It talks to the server only through API v1, the same calls as any client; with
//! `--token` it asks for the token once and keeps it for the browser tab. `/docs/api`
//! renders `GET /v1/openapi.json`, the document the router is tested against.

use super::Shared;
use axum::Router;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use std::sync::{Arc, LazyLock};

/// The API contract, as the repository holds it (api/openapi.yaml).
pub const OPENAPI_YAML: &str = include_str!("../../../api/openapi.yaml");

/// The static files: (path, media type, contents).
const ASSETS: [(&str, &str, &str); 6] = [
    ("/", "text/html; charset=utf-8", include_str!("index.html")),
    (
        "/assets/app.js",
        "text/javascript; charset=utf-8",
        include_str!("app.js"),
    ),
    (
        "/assets/app.css",
        "text/css; charset=utf-8",
        include_str!("app.css"),
    ),
    (
        "/docs/api",
        "text/html; charset=utf-8",
        include_str!("api.html"),
    ),
    (
        "/assets/api.js",
        "text/javascript; charset=utf-8",
        include_str!("api.js"),
    ),
    (
        "/assets/favicon.svg",
        "image/svg+xml",
        include_str!("favicon.svg"),
    ),
];

/// Whether `path` is one of the page's files (served without a token).
pub fn is_asset(path: &str) -> bool {
    ASSETS.iter().any(|(p, _, _)| *p == path)
}

/// The page's own files only; everything else is refused by the browser (no inline
/// script, no other origin), and sockets go back to this server.
const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: \
                   blob:; connect-src 'self' ws: wss:; media-src 'self' blob:; \
                   frame-ancestors 'none'; base-uri 'none'; form-action 'self'";

fn asset(media: &'static str, body: &'static str) -> Response {
    let mut r = (StatusCode::OK, body).into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(media));
    // Revalidated each time: a new server version's page is never mixed with the old one's.
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::HeaderName::from_static("referrer-policy"),
        HeaderValue::from_static("no-referrer"),
    );
    r
}

/// The page's routes (merged into the API router; the token check lets them through).
pub fn router() -> Router<Arc<Shared>> {
    ASSETS
        .iter()
        .fold(Router::new(), |router, &(path, media, body)| {
            router.route(path, get(move || async move { asset(media, body) }))
        })
}

/// `GET /v1/openapi.yaml`: the API document.
pub async fn openapi_yaml() -> Response {
    let mut r = (StatusCode::OK, OPENAPI_YAML).into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/yaml"),
    );
    r
}

/// The scene format's JSON Schema (api/scene.schema.json), made once.
static SCENE_SCHEMA: LazyLock<String> = LazyLock::new(crate::scene::json_schema);

/// `GET /v1/scene.schema.json`: what the API document's `$ref: scene.schema.json` names,
/// beside it, so that a tool loading the document by URL resolves it.
pub async fn scene_schema() -> Response {
    let mut r = (StatusCode::OK, SCENE_SCHEMA.as_str()).into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/schema+json"),
    );
    r
}

/// The document as JSON, converted once.
static OPENAPI_JSON: LazyLock<String> = LazyLock::new(|| {
    let doc: serde_json::Value =
        serde_yaml_ng::from_str(OPENAPI_YAML).expect("api/openapi.yaml parses (tested)");
    serde_json::to_string(&doc).expect("JSON serialises")
});

/// `GET /v1/openapi.json`: the same document as JSON, for tools (and the reference page)
/// that do not read YAML.
pub async fn openapi_json() -> Response {
    let mut r = (StatusCode::OK, OPENAPI_JSON.as_str()).into_response();
    r.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    r
}
