//! The HTTP routes (api/openapi.yaml is their contract): runs, scenes, health, metrics.
//!
//! Every error is problem+json ([`ApiError`]); query strings and bodies are parsed here by
//! hand so that a bad parameter is named in the answer instead of a framework's text.

use super::error::ApiError;
use super::query::{find_run, int_param, param, query_pairs};
use super::resource::resource;
use super::store::{Inserted, ListFilter, NewRun, Queue, RunRow, RunState};
use super::{Shared, auth, download, ws};
use crate::scene::{FieldError, Format, Method, Scene, SceneError, bundled};
use crate::sim::{self, Backend};
use axum::Router;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::extract::{ConnectInfo, DefaultBodyLimit, Extension, Path, RawQuery, Request, State};
use axum::http::{HeaderMap, HeaderValue, Method as HttpMethod, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{MethodRouter, get, post};
use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use clap::ValueEnum;
use serde_json::json;
use std::fmt::Write;
use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use tower_http::cors::{AllowOrigin, CorsLayer};

type Shr = State<Arc<Shared>>;

/// The router and the (method, path) pairs it serves, built from one list.
pub struct RouteTable {
    router: Router<Arc<Shared>>,
    pub entries: Vec<(&'static str, &'static str)>,
}

impl RouteTable {
    fn add(
        mut self,
        path: &'static str,
        methods: &[&'static str],
        route: MethodRouter<Arc<Shared>>,
    ) -> Self {
        self.entries.extend(methods.iter().map(|m| (*m, path)));
        self.router = self.router.route(path, route);
        self
    }
}

/// Every route of API v1.
pub fn route_table() -> RouteTable {
    RouteTable {
        router: Router::new(),
        entries: Vec::new(),
    }
    .add(
        "/v1/runs",
        &["get", "post"],
        get(list_runs).post(create_run),
    )
    .add(
        "/v1/runs/{id}",
        &["get", "delete"],
        get(get_run).delete(delete_run),
    )
    .add("/v1/runs/{id}/cancel", &["post"], post(cancel_run))
    .add("/v1/runs/{id}/links", &["post"], post(create_links))
    .add(
        "/v1/runs/{id}/result.mcap",
        &["get"],
        get(download::result_mcap),
    )
    .add("/v1/runs/{id}/probes", &["get"], get(ws::probes))
    .add(
        "/v1/runs/{id}/wav/{probe}",
        &["get"],
        get(download::probe_wav),
    )
    .add("/v1/scenes", &["get"], get(list_scenes))
    .add("/v1/scenes/check", &["post"], post(check_scene))
    .add("/v1/openapi.yaml", &["get"], get(super::web::openapi_yaml))
    .add("/v1/openapi.json", &["get"], get(super::web::openapi_json))
    .add(
        "/v1/scene.schema.json",
        &["get"],
        get(super::web::scene_schema),
    )
    .add("/healthz", &["get"], get(healthz))
    .add("/readyz", &["get"], get(readyz))
    .add("/metrics", &["get"], get(metrics))
}

/// Whether a request (or a preflight for one) only reads: GET and HEAD, WebSockets
/// included.
fn reads(method: &HttpMethod, headers: &HeaderMap) -> bool {
    let method = if method == HttpMethod::OPTIONS {
        headers
            .get(header::ACCESS_CONTROL_REQUEST_METHOD)
            .and_then(|v| HttpMethod::from_bytes(v.as_bytes()).ok())
            .unwrap_or(HttpMethod::OPTIONS)
    } else {
        method.clone()
    };
    method == HttpMethod::GET || method == HttpMethod::HEAD
}

/// Whether a cross-origin page at `origin` may make this request: `Config::allowed_origins`
/// anything, `Config::read_origins` (or any, with `*` there) only reads.
fn origin_allowed(config: &super::Config, origin: &str, reading: bool) -> bool {
    let listed = |list: &[String]| list.iter().any(|a| a.eq_ignore_ascii_case(origin));
    listed(&config.allowed_origins)
        || (reading
            && (listed(&config.read_origins) || config.read_origins.iter().any(|a| a == "*")))
}

/// The service's router, with the Host and Origin checks, authentication, CORS and the
/// body limit.
pub fn router(shared: Arc<Shared>) -> Router {
    let for_cors = shared.clone();
    let cors = CorsLayer::new()
        .allow_origin(AllowOrigin::predicate(move |origin, parts| {
            origin.to_str().is_ok_and(|o| {
                origin_allowed(&for_cors.config, o, reads(&parts.method, &parts.headers))
            })
        }))
        .allow_methods([
            HttpMethod::GET,
            HttpMethod::POST,
            HttpMethod::DELETE,
            HttpMethod::OPTIONS,
        ])
        .allow_headers([
            header::AUTHORIZATION,
            header::CONTENT_TYPE,
            header::RANGE,
            header::IF_NONE_MATCH,
            header::IF_RANGE,
            header::HeaderName::from_static("idempotency-key"),
        ])
        .expose_headers([
            header::CONTENT_RANGE,
            header::CONTENT_LENGTH,
            header::ACCEPT_RANGES,
            header::ETAG,
            header::LOCATION,
        ]);
    route_table()
        .router
        .merge(super::web::router())
        .fallback(|| async { ApiError::not_found("no such route; see api/openapi.yaml") })
        .method_not_allowed_fallback(|| async {
            ApiError::new(
                StatusCode::METHOD_NOT_ALLOWED,
                "method-not-allowed",
                "Method not allowed",
                "this route does not take that method; see api/openapi.yaml",
            )
        })
        // The body limit is body_limit's alone (axum's own would refuse past 2 MB).
        .layer(DefaultBodyLimit::disable())
        .layer(middleware::from_fn_with_state(shared.clone(), body_limit))
        .layer(middleware::from_fn_with_state(shared.clone(), authenticate))
        .layer(middleware::from_fn_with_state(
            shared.clone(),
            host_and_origin,
        ))
        // CORS outside them: preflights carry no token and must be answered before auth.
        .layer(cors)
        // The access log outermost: every request, refused ones and preflights included.
        .layer(middleware::from_fn_with_state(shared.clone(), access_log))
        .with_state(shared)
}

/// The 413 problem for a body over `limit` bytes.
fn body_too_large(limit: usize) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "body-too-large",
        "Request body too large",
        format!("the body is larger than this server's limit of {limit} bytes"),
    )
}

/// Refuses a body over `Limits::max_body_bytes` with 413 once it has been read, discarding
/// it, up to 8 times the limit (at least 8 MiB): hyper closes a connection whose request
/// body is unread, so a client still sending when the answer came would see its
/// connection reset (or a broken pipe) instead of the problem. Beyond that, and where the
/// client waits for `100 Continue` before sending, it is answered at once with
/// `Connection: close`. A body within the limit goes on as it came (a chunked one
/// buffered).
async fn body_limit(State(shared): Shr, request: Request, next: Next) -> Response {
    use futures_util::StreamExt;
    let limit = shared.config.limits.max_body_bytes;
    let headers = request.headers();
    let declared = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok()?.trim().parse::<u64>().ok());
    let chunked = headers.contains_key(header::TRANSFER_ENCODING);
    if !chunked && declared.unwrap_or(0) <= limit as u64 {
        return next.run(request).await;
    }
    let cap = (limit as u64).saturating_mul(8).max(8 << 20);
    let waits = headers
        .get(header::EXPECT)
        .is_some_and(|v| v.as_bytes().eq_ignore_ascii_case(b"100-continue"));
    let at_once = || {
        let mut r = body_too_large(limit).into_response();
        r.headers_mut()
            .insert(header::CONNECTION, HeaderValue::from_static("close"));
        r
    };
    if declared.is_some_and(|n| n > limit as u64) && (waits || declared > Some(cap)) {
        return at_once();
    }
    let (parts, body) = request.into_parts();
    let mut stream = body.into_data_stream();
    let (mut kept, mut seen) = (Vec::new(), 0u64);
    while let Some(chunk) = stream.next().await {
        let chunk = match chunk {
            Ok(c) => c,
            Err(e) => {
                return ApiError::bad_request("bad-body", format!("cannot read the body: {e}"))
                    .into_response();
            }
        };
        seen += chunk.len() as u64;
        if seen <= limit as u64 {
            kept.extend_from_slice(&chunk);
        } else if seen > cap {
            return at_once();
        } else {
            kept = Vec::new();
        }
    }
    if seen > limit as u64 {
        return body_too_large(limit).into_response();
    }
    next.run(Request::from_parts(parts, axum::body::Body::from(kept)))
        .await
}

/// The client's address as the access log found it, for the layers inside it.
#[derive(Clone, Copy)]
struct ClientAddress(Option<IpAddr>);

/// The access log (target `sphonic::access`, level info): one line per request with its
/// method, path and query (a signed link's signature left out), status, time to the
/// response's head, client address and token name.
async fn access_log(State(shared): Shr, mut request: Request, next: Next) -> Response {
    let started = std::time::Instant::now();
    let method = request.method().clone();
    let target = logged_target(request.uri());
    let client = client_address(&shared, &request);
    // Found once: authentication's quota key is the same address.
    request.extensions_mut().insert(ClientAddress(client));
    let response = next.run(request).await;
    let token = match response.extensions().get::<auth::Caller>() {
        Some(auth::Caller::Token(name)) => Some(name.clone()),
        Some(auth::Caller::Link(name)) => Some(format!("{name} (link)")),
        _ => None,
    };
    tracing::info!(
        target: "sphonic::access",
        method = %method,
        // A URI holds visible ASCII only (the parser refuses the rest): safe unquoted.
        path = %target,
        status = response.status().as_u16(),
        ms = (started.elapsed().as_secs_f64() * 1e4).round() / 10.0,
        client = %client.map_or_else(|| "-".to_string(), |c| c.to_string()),
        token = token.as_deref().unwrap_or("-"),
        "request"
    );
    response
}

/// A request's path and query for the log, a signed link's `signature` replaced by `…`.
fn logged_target(uri: &axum::http::Uri) -> String {
    let Some(query) = uri.query() else {
        return uri.path().to_string();
    };
    let query: Vec<String> = query
        .split('&')
        .map(|pair| match pair.split_once('=') {
            Some(("signature", _)) => "signature=…".to_string(),
            _ => pair.to_string(),
        })
        .collect();
    format!("{}?{}", uri.path(), query.join("&"))
}

/// Routes a server with a token answers without one: liveness and readiness probes cannot
/// send it (and `/metrics` too with `Config::open_metrics`).
/// The web page and the API document are open as well: they hold no run's data, and the
/// page's login form must load before it has a token.
const OPEN_ROUTES: [&str; 5] = [
    "/healthz",
    "/readyz",
    "/v1/openapi.yaml",
    "/v1/openapi.json",
    "/v1/scene.schema.json",
];

/// The credentials of an `Authorization: Bearer <token>` header (the scheme is
/// case-insensitive, RFC 9110 §11.1).
fn bearer(value: &str) -> Option<&str> {
    let (scheme, credentials) = value.trim().split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then(|| credentials.trim_start())
}

/// The host name of a `Host` header value: the port and an IPv6 literal's brackets taken
/// off, lower case.
fn host_name(value: &str) -> String {
    let v = value.trim();
    let name = if let Some(rest) = v.strip_prefix('[') {
        rest.split(']').next().unwrap_or("")
    } else {
        v.rsplit_once(':').map_or(v, |(name, port)| {
            if port.chars().all(|c| c.is_ascii_digit()) {
                name
            } else {
                v
            }
        })
    };
    name.trim_end_matches('.').to_ascii_lowercase()
}

/// DNS rebinding and cross-site requests (issue 20): the `Host` header must name this
/// server (`Config::allowed_hosts`), and a request from a web page (an `Origin` header)
/// must come from the server's own origin or an allowed one, any origin only to read.
/// Clients that are not browsers send no `Origin` and pass.
async fn host_and_origin(State(shared): Shr, request: Request, next: Next) -> Response {
    let headers = request.headers();
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .map(str::to_string)
        .or_else(|| request.uri().authority().map(|a| a.to_string()))
        .unwrap_or_default();
    if let Some(allowed) = &shared.config.allowed_hosts {
        let name = host_name(&host);
        if !allowed.iter().any(|a| a.eq_ignore_ascii_case(&name)) {
            return ApiError::new(
                StatusCode::FORBIDDEN,
                "host-not-allowed",
                "Host not allowed",
                format!(
                    "this server answers to {} only, not to Host {:?}; start it with \
                     --allowed-hosts to add a name",
                    allowed.join(", "),
                    host
                ),
            )
            .into_response();
        }
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let origin = origin.to_str().unwrap_or("");
        let own = ["http", "https"]
            .iter()
            .any(|scheme| origin.eq_ignore_ascii_case(&format!("{scheme}://{host}")));
        let reading = reads(request.method(), headers);
        if !own && !origin_allowed(&shared.config, origin, reading) {
            let what = if reading { "read from" } else { "change" };
            return ApiError::new(
                StatusCode::FORBIDDEN,
                "origin-not-allowed",
                "Origin not allowed",
                format!(
                    "a web page at {origin:?} may not {what} this server; start it with \
                     --allow-origin {origin} (or --allow-read-origin, to let it read) to \
                     allow it"
                ),
            )
            .into_response();
        }
    }
    next.run(request).await
}

/// The client's address: the peer's, or the one a trusted proxy forwarded for.
pub fn client_address(shared: &Shared, request: &Request) -> Option<IpAddr> {
    if let Some(ClientAddress(found)) = request.extensions().get::<ClientAddress>() {
        return *found;
    }
    let peer = request
        .extensions()
        .get::<ConnectInfo<SocketAddr>>()?
        .0
        .ip();
    let forwarded: Vec<&str> = request
        .headers()
        .get_all("x-forwarded-for")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .collect();
    Some(auth::client_address(
        peer,
        &forwarded,
        &shared.config.trusted_proxies,
    ))
}

/// Takes a signed link's parameters out of the request's query (the routes never see
/// them): `None` when it has none, an error naming a missing or malformed one.
fn take_link_params(request: &mut Request) -> Result<Option<auth::LinkParams>, ApiError> {
    let Some(query) = request.uri().query() else {
        return Ok(None);
    };
    // A malformed query is the route's to report.
    let Ok(pairs) = serde_urlencoded::from_str::<Vec<(String, String)>>(query) else {
        return Ok(None);
    };
    let Some(link) =
        auth::LinkParams::from_query(&pairs).map_err(|e| ApiError::bad_request("bad-query", e))?
    else {
        return Ok(None);
    };
    let rest: Vec<_> = pairs
        .into_iter()
        .filter(|(k, _)| !auth::LINK_PARAMS.contains(&k.as_str()))
        .collect();
    let rest = serde_urlencoded::to_string(&rest).unwrap_or_default();
    let path = request.uri().path();
    let path_and_query = if rest.is_empty() {
        path.to_string()
    } else {
        format!("{path}?{rest}")
    };
    let mut parts = request.uri().clone().into_parts();
    parts.path_and_query = path_and_query.parse().ok();
    if let Ok(uri) = axum::http::Uri::from_parts(parts) {
        *request.uri_mut() = uri;
    }
    Ok(Some(link))
}

/// Who the request comes from ([`auth::Caller`], a request extension for the routes):
/// a token (`Authorization: Bearer`, or a WebSocket's `bearer.` subprotocol), a link a
/// token signed (reads of one run only), or, on a server without tokens or on an open
/// route, an address.
async fn authenticate(State(shared): Shr, mut request: Request, next: Next) -> Response {
    let path = request.uri().path().to_string();
    let open = OPEN_ROUTES.contains(&path.as_str())
        || super::web::is_asset(&path)
        || (path == "/metrics" && shared.config.open_metrics);
    let link = match take_link_params(&mut request) {
        Ok(link) => link,
        Err(e) => return e.into_response(),
    };
    let tokens = &shared.config.tokens;
    let caller = if tokens.is_empty() || open {
        auth::Caller::Address(
            client_address(&shared, &request).unwrap_or(IpAddr::from([0, 0, 0, 0])),
        )
    } else {
        let headers = request.headers();
        let given = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(bearer)
            .map(|g| g.as_bytes().to_vec())
            .or_else(|| subprotocol_token(headers));
        let reading = matches!(*request.method(), HttpMethod::GET | HttpMethod::HEAD);
        match (given.and_then(|g| auth::token_for(tokens, &g)), link) {
            (Some(token), _) => auth::Caller::Token(token.name.clone()),
            (None, Some(link)) if reading => {
                match auth::verify_link(tokens, &path, &link, auth::unix_now()) {
                    Ok(token) => auth::Caller::Link(token.name.clone()),
                    Err(e) => return unauthorized(e.to_string()),
                }
            }
            (None, Some(_)) => {
                return unauthorized(
                    "a signed link only reads (GET); this request needs the token".into(),
                );
            }
            (None, None) => {
                return unauthorized(
                    "this server needs `Authorization: Bearer <token>` on every request but \
                     /healthz, /readyz, the web page and the API document (a browser's \
                     WebSocket may send the token as the subprotocol `bearer.<base64url \
                     token>`; a link from POST /v1/runs/{id}/links needs none)"
                        .into(),
                );
            }
        }
    };
    request.extensions_mut().insert(caller.clone());
    let mut response = next.run(request).await;
    // For the access log.
    response.extensions_mut().insert(caller);
    response
}

fn unauthorized(detail: String) -> Response {
    ApiError::new(
        StatusCode::UNAUTHORIZED,
        "unauthorized",
        "Unauthorized",
        detail,
    )
    .with_header(header::WWW_AUTHENTICATE, "Bearer realm=\"sphonic\"")
    .into_response()
}

/// The token a browser's WebSocket offers as the subprotocol `bearer.<base64url token>`
/// (browsers cannot set `Authorization` there; see the ws module).
fn subprotocol_token(headers: &HeaderMap) -> Option<Vec<u8>> {
    headers
        .get_all(header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .find_map(|p| p.trim().strip_prefix("bearer."))
        .and_then(|t| URL_SAFE_NO_PAD.decode(t.trim_end_matches('=')).ok())
}

/// Reads a scene from a request body: JSON or TOML by Content-Type, sniffed when absent.
fn scene_from_body(
    headers: &HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<(Scene, Format, String), ApiError> {
    // Over the limit, body_limit answered already.
    let body = body.map_err(|e| {
        ApiError::bad_request("bad-body", format!("cannot read the request body: {e}"))
    })?;
    let text = String::from_utf8(body.to_vec())
        .map_err(|e| ApiError::bad_request("bad-body", format!("the body is not UTF-8: {e}")))?;
    let media = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .map(|v| {
            v.split(';')
                .next()
                .unwrap_or("")
                .trim()
                .to_ascii_lowercase()
        });
    let sniffed = if text.trim_start().starts_with('{') {
        Format::Json
    } else {
        Format::Toml
    };
    let format = match media.as_deref() {
        // What `curl --data-binary @scene.toml` sends without `-H Content-Type`, and what
        // an upload without a type gets: the body says which it is.
        None
        | Some("")
        | Some("text/plain")
        | Some("application/x-www-form-urlencoded")
        | Some("application/octet-stream") => sniffed,
        Some("application/json") => Format::Json,
        Some(m) if m.ends_with("+json") => Format::Json,
        Some("application/toml" | "text/toml" | "application/x-toml") => Format::Toml,
        Some(other) => {
            return Err(ApiError::new(
                StatusCode::UNSUPPORTED_MEDIA_TYPE,
                "unsupported-media-type",
                "Unsupported media type",
                format!("a scene is application/json or application/toml, not `{other}`"),
            ));
        }
    };
    let scene = Scene::parse(&text, format).map_err(|e| match e {
        SceneError::Io { .. } => ApiError::internal(e),
        other => ApiError::invalid_scene(other.field_errors()),
    })?;
    Ok((scene, format, text))
}

/// Field errors for a scene that is valid but bigger than this server takes.
fn limit_errors(shared: &Shared, scene: &Scene, est: &sim::CostEstimate) -> Vec<FieldError> {
    let l = &shared.config.limits;
    let mut errors = Vec::new();
    let (max, field) = match scene.method() {
        Method::Sph => (l.max_particles, "sph.spacing"),
        Method::Lumped => (l.max_masses, "lumped.masses"),
        Method::Fdtd => (l.max_cells, "fdtd.spacing"),
    };
    if est.elements > max {
        errors.push(FieldError::new(
            field,
            format!(
                "the scene has {} {}; this server takes at most {max}",
                est.elements, est.element_name
            ),
        ));
    }
    if est.steps > l.max_steps {
        errors.push(FieldError::new(
            "duration",
            format!(
                "{} s takes {} steps of {:.3e} s; this server runs at most {} steps",
                scene.duration(),
                est.steps,
                est.dt,
                l.max_steps
            ),
        ));
    }
    if est.memory_bytes > l.max_run_memory {
        errors.push(FieldError::new(
            field,
            format!(
                "the solver needs about {}; this server runs at most {} per run (sphonic \
                 serve --max-run-memory)",
                crate::math::human_bytes(est.memory_bytes),
                crate::math::human_bytes(l.max_run_memory)
            ),
        ));
    }
    if est.seconds > l.max_run_seconds {
        errors.push(FieldError::new(
            "duration",
            format!(
                "the run is estimated at {} ({} steps of {} {} at {:.1e} updates per \
                 second); this server runs at most {} per run (sphonic serve \
                 --max-run-hours)",
                seconds_text(est.seconds),
                est.steps,
                est.elements,
                est.element_name,
                est.assumed_rate,
                seconds_text(l.max_run_seconds)
            ),
        ));
    }
    if est.file_bytes > l.max_run_file {
        errors.push(FieldError::new(
            "duration",
            format!(
                "the run file would take about {}; this server records at most {} per run \
                 (sphonic serve --max-run-file; lower the output rates or the duration)",
                crate::math::human_bytes(est.file_bytes),
                crate::math::human_bytes(l.max_run_file)
            ),
        ));
    }
    if est.probe_samples > l.max_probe_samples {
        errors.push(FieldError::new(
            "output.sample_rate",
            format!(
                "the run would record {} probe samples; this server keeps at most {}",
                est.probe_samples, l.max_probe_samples
            ),
        ));
    }
    errors
}

/// Seconds as s, min or h.
fn seconds_text(s: f64) -> String {
    if s >= 3600.0 {
        format!("{:.2} h", s / 3600.0)
    } else if s >= 60.0 {
        format!("{:.1} min", s / 60.0)
    } else {
        format!("{s:.3} s")
    }
}

fn parse_backend(pairs: &[(String, String)], method: Method) -> Result<Backend, ApiError> {
    let backend = match param(pairs, "backend") {
        None => Backend::Auto,
        Some(b) => Backend::from_str(b, true).map_err(|_| {
            let names: Vec<String> = Backend::value_variants()
                .iter()
                .map(|v| v.as_str().to_string())
                .collect();
            ApiError::bad_request(
                "bad-query",
                format!(
                    "query parameter `backend`: unknown backend `{b}` (one of {})",
                    names.join(", ")
                ),
            )
        })?,
    };
    sim::resolve_backend(method, backend).map_err(|e| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "backend-mismatch",
            "Backend cannot run this scene",
            format!("query parameter `backend`: {e}"),
        )
    })?;
    Ok(backend)
}

/// A run submission, however it arrived.
pub struct Submission {
    pub scene: Scene,
    pub format: Format,
    pub text: String,
    pub backend: Backend,
    pub max_attempts: i64,
    pub client: String,
    pub idempotency_key: Option<String>,
}

/// Checks limits and queues a run; returns it and whether it is an earlier run replayed
/// for the same idempotency key.
pub fn submit(shared: &Shared, s: Submission) -> Result<(RunRow, bool), ApiError> {
    if !shared.intake_open.load(Ordering::Acquire) {
        return Err(ApiError::unavailable(
            "the server is shutting down and takes no new runs",
        ));
    }
    let est = sim::estimate(&s.scene);
    let too_big = limit_errors(shared, &s.scene, &est);
    if !too_big.is_empty() {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "scene-too-large",
            "The scene is larger than this server runs",
            "the scene is valid but exceeds this server's limits; each is listed in `errors`",
        )
        .with_errors(too_big));
    }
    if let Some(why) = super::disk_shortfall(shared, est.file_bytes) {
        return Err(ApiError::new(
            StatusCode::INSUFFICIENT_STORAGE,
            "insufficient-storage",
            "Not enough disk space",
            why,
        ));
    }
    let all: i64 = [Queue::Gpu, Queue::Cpu]
        .into_iter()
        .map(|q| shared.store.queue_depth(q))
        .sum::<super::store::StoreResult<i64>>()?;
    if all >= shared.config.limits.max_queued {
        return Err(ApiError::new(
            StatusCode::SERVICE_UNAVAILABLE,
            "queue-full",
            "The queue is full",
            format!(
                "{all} runs are queued; this server queues at most {} (sphonic serve \
                 --max-queued): try again later",
                shared.config.limits.max_queued
            ),
        )
        .with_header(header::RETRY_AFTER, "60"));
    }
    let queued = shared.store.queued_by_client(&s.client)?;
    if queued >= shared.config.limits.max_queued_per_client {
        return Err(ApiError::new(
            StatusCode::TOO_MANY_REQUESTS,
            "too-many-queued",
            "Too many queued runs",
            format!(
                "you have {queued} runs queued; this server queues at most {} per {} \
                 (sphonic serve --max-queued-per-client)",
                shared.config.limits.max_queued_per_client,
                if s.client.starts_with("token:") {
                    "token"
                } else {
                    "client address"
                }
            ),
        )
        .with_header(header::RETRY_AFTER, "30"));
    }
    let new = NewRun {
        id: uuid::Uuid::new_v4().to_string(),
        client: s.client,
        idempotency_key: s.idempotency_key,
        scene_name: s.scene.name.clone(),
        method: est.method.to_string(),
        queue: match s.scene.method() {
            Method::Sph => Queue::Gpu,
            Method::Lumped | Method::Fdtd => Queue::Cpu,
        },
        backend: s.backend.as_str().to_string(),
        source: s.text,
        format: super::store::format_name(s.format).to_string(),
        estimate: serde_json::to_string(&est).expect("estimate serialises"),
        max_attempts: s.max_attempts,
    };
    match shared.store.insert(&new)? {
        Inserted::New(row) => {
            // The scene name is the user's: Debug-quoted, so that no control character it
            // holds can start a line of its own in the log.
            tracing::info!(run = %row.id, scene = ?row.scene_name, queue = row.queue.as_str(), "run queued");
            shared.board.notify();
            Ok((row, false))
        }
        Inserted::Existing(row) if row.source == new.source && row.backend == new.backend => {
            Ok((row, true))
        }
        Inserted::Existing(row) => Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "idempotency-key-reused",
            "Idempotency key reused",
            format!(
                "header `Idempotency-Key` was already used for run {} with a different scene or backend",
                row.id
            ),
        )),
    }
}

async fn create_run(
    State(shared): Shr,
    Extension(caller): Extension<auth::Caller>,
    RawQuery(raw): RawQuery,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    if !shared.intake_open.load(Ordering::Acquire) {
        return Err(ApiError::unavailable(
            "the server is shutting down and takes no new runs",
        ));
    }
    let pairs = query_pairs(raw.as_deref(), &["backend", "max_attempts"])?;
    let idempotency_key = idempotency_key(&headers)?;
    let (scene, format, text) = scene_from_body(&headers, body)?;
    let backend = parse_backend(&pairs, scene.method())?;
    let max_attempts = int_param(&pairs, "max_attempts", 1, 5)?.unwrap_or(2) as i64;
    let (row, replayed) = submit(
        &shared,
        Submission {
            scene,
            format,
            text,
            backend,
            max_attempts,
            client: caller.quota_key(),
            idempotency_key,
        },
    )?;
    let body = resource(&shared, &row)?;
    let mut response = (StatusCode::ACCEPTED, axum::Json(body)).into_response();
    let h = response.headers_mut();
    h.insert(
        header::LOCATION,
        HeaderValue::from_str(&format!("/v1/runs/{}", row.id)).expect("ascii"),
    );
    if replayed {
        h.insert("idempotent-replayed", HeaderValue::from_static("true"));
    }
    Ok(response)
}

fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, ApiError> {
    let Some(v) = headers.get("idempotency-key") else {
        return Ok(None);
    };
    match v.to_str() {
        Ok(s) if !s.is_empty() && s.len() <= 255 => Ok(Some(s.to_string())),
        _ => Err(ApiError::bad_request(
            "bad-header",
            "header `Idempotency-Key` must be 1 to 255 visible ASCII characters",
        )),
    }
}

async fn get_run(
    State(shared): Shr,
    Path(id): Path<String>,
    RawQuery(raw): RawQuery,
) -> Result<Response, ApiError> {
    query_pairs(raw.as_deref(), &[])?;
    let row = find_run(&shared, &id)?;
    Ok(axum::Json(resource(&shared, &row)?).into_response())
}

const MAX_PAGE: u64 = 200;

async fn list_runs(State(shared): Shr, RawQuery(raw): RawQuery) -> Result<Response, ApiError> {
    let pairs = query_pairs(
        raw.as_deref(),
        &["state", "method", "scene", "limit", "cursor"],
    )?;
    let state = match param(&pairs, "state") {
        None => None,
        Some(s) => Some(RunState::parse(s).ok_or_else(|| {
            let names: Vec<&str> = RunState::ALL.iter().map(|s| s.as_str()).collect();
            ApiError::bad_request(
                "bad-query",
                format!(
                    "query parameter `state`: unknown state `{s}` (one of {})",
                    names.join(", ")
                ),
            )
        })?),
    };
    let before_seq = match param(&pairs, "cursor") {
        None => None,
        Some(c) => Some(decode_cursor(c).ok_or_else(|| {
            ApiError::bad_request(
                "bad-query",
                "query parameter `cursor` is not a cursor (the digits of a page's `next_cursor`)",
            )
        })?),
    };
    // The methods openapi lists; an empty or unknown one is refused (it matched nothing).
    let methods = Method::ALL.map(Method::as_str);
    let method = match param(&pairs, "method") {
        Some(m) if !methods.contains(&m) => {
            return Err(ApiError::bad_request(
                "bad-query",
                format!(
                    "query parameter `method`: unknown method `{m}` (one of {})",
                    methods.join(", ")
                ),
            ));
        }
        m => m.map(String::from),
    };
    let limit = int_param(&pairs, "limit", 1, MAX_PAGE)?.unwrap_or(50) as usize;
    let filter = ListFilter {
        state,
        method,
        scene: param(&pairs, "scene").map(String::from),
        before_seq,
        limit: limit + 1,
    };
    let mut rows = shared.store.list(&filter)?;
    let more = rows.len() > limit;
    rows.truncate(limit);
    let next = more
        .then(|| rows.last().map(|r| encode_cursor(r.seq)))
        .flatten();
    let runs = rows
        .iter()
        .map(|r| resource(&shared, r))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(axum::Json(json!({ "runs": runs, "next_cursor": next })).into_response())
}

/// A listing's cursor: the position after the last run of the page (runs come newest
/// first), as the API document's pattern has it, so that every cursor it allows is one.
fn encode_cursor(seq: i64) -> String {
    seq.to_string()
}

fn decode_cursor(c: &str) -> Option<i64> {
    if c.is_empty() || c.len() > 18 || !c.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    c.parse().ok()
}

async fn cancel_run(State(shared): Shr, Path(id): Path<String>) -> Result<Response, ApiError> {
    let row = find_run(&shared, &id)?;
    if row.state == RunState::Queued && shared.store.cancel_queued(&row.id)? {
        let row = find_run(&shared, &id)?;
        return Ok(axum::Json(resource(&shared, &row)?).into_response());
    }
    if let Some(active) = shared.active(&row.id) {
        active.stop(super::worker::StopReason::Cancelled);
        // Recorded too, so every node's view of the run says so.
        let _ = shared.store.request_cancel(&row.id);
        let row = find_run(&shared, &id)?;
        return Ok((StatusCode::ACCEPTED, axum::Json(resource(&shared, &row)?)).into_response());
    }
    // Held by a worker in another process: it sees the request at its next heartbeat.
    if row.state == RunState::Running && shared.store.request_cancel(&row.id)? {
        let row = find_run(&shared, &id)?;
        return Ok((StatusCode::ACCEPTED, axum::Json(resource(&shared, &row)?)).into_response());
    }
    let row = find_run(&shared, &id)?;
    Err(ApiError::conflict(
        "run-finished",
        format!(
            "run {} has already ended ({}); there is nothing to cancel",
            row.id,
            row.state.as_str()
        ),
    ))
}

/// Deletes a run that has ended (record, run file, kept probe log): 204; 409 while it is
/// queued or running.
/// `POST /v1/runs/{id}/links?expires_in=S`: URLs that read the run (its record, file,
/// probe stream, WAVs) without the token until they expire, for a browser's download or
/// WebSocket and for Foxglove, which cannot send a header. Signed with the caller's token
/// (HMAC-SHA256): replacing or removing that token ends them. On a server without tokens
/// the links are the plain paths.
async fn create_links(
    State(shared): Shr,
    Extension(caller): Extension<auth::Caller>,
    Path(id): Path<String>,
    RawQuery(raw): RawQuery,
) -> Result<Response, ApiError> {
    let pairs = query_pairs(raw.as_deref(), &["expires_in"])?;
    let expires_in = int_param(&pairs, "expires_in", 1, auth::MAX_LINK_SECONDS)?.unwrap_or(3600);
    let row = find_run(&shared, &id)?;
    let token = match &caller {
        auth::Caller::Token(name) => shared.config.tokens.iter().find(|t| &t.name == name),
        // No token (and a link cannot make links: it would outlive itself): plain paths.
        auth::Caller::Link(_) | auth::Caller::Address(_) => None,
    };
    let expires = auth::unix_now() + expires_in;
    let query = token.map(|t| auth::link_query(t, &row.id, expires));
    let with = |path: String| match &query {
        Some(q) => format!("{path}?{q}"),
        None => path,
    };
    let base = format!("/v1/runs/{}", row.id);
    let probes: Vec<String> = row
        .scene()
        .map(|scene| scene.file.probes.iter().map(|p| p.name.clone()).collect())
        .unwrap_or_default();
    let wav: serde_json::Map<String, serde_json::Value> = probes
        .iter()
        .map(|name| {
            let path = format!("{base}/wav/{}", percent_segment(name));
            (name.clone(), json!(with(path)))
        })
        .collect();
    let body = json!({
        "run": row.id,
        "signed": query.is_some(),
        "expires_at": query.as_ref().map(|_| super::time::format_unix_ms(expires as i64 * 1000)),
        "query": query,
        "links": {
            "self": with(base.clone()),
            "result": with(format!("{base}/result.mcap")),
            "probes": with(format!("{base}/probes")),
            "wav": wav,
        },
    });
    let mut response = (StatusCode::OK, axum::Json(body)).into_response();
    response
        .headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(response)
}

/// A path segment with everything but unreserved characters percent-encoded.
fn percent_segment(s: &str) -> String {
    s.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || matches!(b, b'-' | b'.' | b'_' | b'~') {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}

async fn delete_run(State(shared): Shr, Path(id): Path<String>) -> Result<Response, ApiError> {
    let row = find_run(&shared, &id)?;
    let deleted = shared
        .delete_run(&row.id)
        .map_err(|e| ApiError::internal(format!("cannot delete run {}: {e:#}", row.id)))?;
    if !deleted {
        let row = find_run(&shared, &id)?;
        return Err(ApiError::conflict(
            "run-active",
            format!(
                "run {} is {}: cancel it first (POST /v1/runs/{}/cancel), then delete it",
                row.id,
                row.state.as_str(),
                row.id
            ),
        ));
    }
    Ok(StatusCode::NO_CONTENT.into_response())
}

/// The first comment paragraph of a bundled scene: what it shows.
fn description(text: &str) -> String {
    let mut out = String::new();
    for line in text.lines() {
        let Some(c) = line.strip_prefix('#') else {
            break;
        };
        let c = c.trim();
        if c.is_empty() {
            break;
        }
        if !out.is_empty() {
            out.push(' ');
        }
        out.push_str(c);
    }
    out
}

async fn list_scenes() -> Result<Response, ApiError> {
    let mut scenes = Vec::new();
    for name in bundled::names() {
        let text = bundled::find(name).expect("listed scene exists");
        let scene = Scene::parse(text, Format::Toml)
            .map_err(|e| ApiError::internal(format!("bundled scene {name}: {e}")))?;
        let est = sim::estimate(&scene);
        scenes.push(json!({
            "name": name,
            "method": est.method,
            "dims": est.dims,
            "description": description(text),
            "estimate": est,
            "source": text,
        }));
    }
    Ok(axum::Json(json!({ "scenes": scenes })).into_response())
}

async fn check_scene(
    State(shared): Shr,
    RawQuery(raw): RawQuery,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> Result<Response, ApiError> {
    let pairs = query_pairs(raw.as_deref(), &["backend"])?;
    let (scene, _, _) = scene_from_body(&headers, body)?;
    let backend = parse_backend(&pairs, scene.method())?;
    let est = sim::estimate(&scene);
    let limits = limit_errors(&shared, &scene, &est);
    Ok(axum::Json(json!({
        "valid": true,
        "runnable": limits.is_empty(),
        "name": scene.name,
        "method": est.method,
        "backend": backend.as_str(),
        "warnings": scene.warnings,
        "limit_errors": limits,
        "estimate": est,
    }))
    .into_response())
}

async fn healthz(State(shared): Shr) -> Result<Response, ApiError> {
    let stopping = !shared.intake_open.load(Ordering::Acquire);
    Ok(axum::Json(json!({
        "status": if stopping { "stopping" } else { "ok" },
        "version": env!("CARGO_PKG_VERSION"),
        "uptime_seconds": shared.started.elapsed().as_secs_f64(),
        "workers": {
            "gpu": usize::from(shared.config.gpu_worker),
            "cpu": shared.config.cpu_workers,
        },
        "queue_depth": {
            "gpu": shared.store.queue_depth(Queue::Gpu)?,
            "cpu": shared.store.queue_depth(Queue::Cpu)?,
        },
    }))
    .into_response())
}

/// Readiness: 200 while the server takes runs, its store answers and its run folder takes
/// a file; else 503 `not-ready`, naming each check that failed.
async fn readyz(State(shared): Shr) -> Response {
    let mut failing = Vec::new();
    if !shared.intake_open.load(Ordering::Acquire) {
        failing.push("the server is shutting down and takes no new runs".to_string());
    }
    if let Err(e) = shared.store.queue_depth(Queue::Cpu) {
        failing.push(format!("the run store does not answer: {e}"));
    }
    let probe = shared.runs_dir.join(".readyz");
    if let Err(e) = std::fs::write(&probe, b"ready").and_then(|_| std::fs::remove_file(&probe)) {
        failing.push(format!(
            "the run folder {} takes no file: {e}",
            shared.runs_dir.display()
        ));
    }
    if failing.is_empty() {
        return axum::Json(json!({ "status": "ready" })).into_response();
    }
    ApiError::new(
        StatusCode::SERVICE_UNAVAILABLE,
        "not-ready",
        "Not ready",
        failing.join("; "),
    )
    .into_response()
}

async fn metrics(State(shared): Shr) -> Result<Response, ApiError> {
    let mut m = String::new();
    let _ = writeln!(
        m,
        "# HELP sphonic_queue_depth Runs waiting, by queue.\n# TYPE sphonic_queue_depth gauge"
    );
    for q in [Queue::Gpu, Queue::Cpu] {
        let _ = writeln!(
            m,
            "sphonic_queue_depth{{queue=\"{}\"}} {}",
            q.as_str(),
            shared.store.queue_depth(q)?
        );
    }
    let _ = writeln!(
        m,
        "# HELP sphonic_runs Runs in the store, by state.\n# TYPE sphonic_runs gauge"
    );
    for (state, n) in shared.store.count_by_state()? {
        let _ = writeln!(m, "sphonic_runs{{state=\"{}\"}} {n}", state.as_str());
    }
    let _ = writeln!(
        m,
        "# HELP sphonic_run_steps_per_second Solver steps per second of each running run.\n# TYPE sphonic_run_steps_per_second gauge"
    );
    for run in shared.active_runs() {
        let rate = run
            .progress
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .as_ref()
            .map_or(0.0, |p| p.steps_per_second);
        let _ = writeln!(
            m,
            "sphonic_run_steps_per_second{{run=\"{}\"}} {rate}",
            run.id
        );
    }
    let _ = writeln!(
        m,
        "# HELP sphonic_websocket_clients Open probe WebSockets.\n# TYPE sphonic_websocket_clients gauge\nsphonic_websocket_clients {}",
        shared.ws_clients.load(Ordering::Relaxed)
    );
    Ok((
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        m,
    )
        .into_response())
}
