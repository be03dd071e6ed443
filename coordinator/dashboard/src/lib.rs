//! The coordinator's browser dashboard (issue 9): one web page and a small JSON API on the
//! coordinator's own HTTP port.
//!
//! The page (`assets/`: plain HTML, CSS and vanilla JS drawing SVG) is compiled into the binary
//! and fetches nothing from anywhere but this server. It draws the parcel, the rows, the
//! turning areas, the virtual obstacles, the survey grid and every vehicle on the local ENU frame,
//! and shows the mission's phases, the task ledger and the alerts, live over server-sent events.
//!
//! | path | what |
//! | --- | --- |
//! | `/` | the page (`/app.js`, `/style.css` are its script and style sheet) |
//! | `/api/status` | the [`FleetStatus`] JSON, exactly as [`vigna_wire::to_json`] gives it |
//! | `/api/map` | the [`MapResource`] JSON likewise; 404 with a JSON error body when there is no map yet |
//! | `/api/map?view=outline` | the same without meshes, occupancy cells and terrain heights ([`outline::outline`]) |
//! | `/api/events` | SSE: `status` (the FleetStatus JSON, at most [`STATUS_EVENTS_PER_S`] a second) and `map` (`{version, hash}`) |
//!
//! Unknown paths get a 404, unknown query parameters a 400, both with a `{"error": ...}` body.

pub mod outline;
pub mod query;
mod sse;

use std::future::{Future, IntoFuture};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use axum::Router;
use axum::body::Bytes;
use axum::extract::{RawQuery, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use tokio::sync::{Semaphore, watch};
use vigna_wire::messages::{FleetStatus, MapResource};

pub use query::{DEFAULT_HTTP_ADDR, MapView, parse_http_flag};

/// What the dashboard shows: the coordinator keeps both channels current.
#[derive(Debug, Clone)]
pub struct DashboardFeed {
    /// The fleet status, as served on `vigna/FLEET/status`.
    pub status: watch::Receiver<Arc<FleetStatus>>,
    /// The latest published map, `None` until the first one.
    pub map: watch::Receiver<Option<Arc<MapResource>>>,
}

/// The most `status` events one SSE client gets per second.
pub const STATUS_EVENTS_PER_S: u32 = 5;

/// How many SSE clients may be connected at once; more get a 503.
pub const MAX_EVENT_CLIENTS: usize = 64;

/// How long `serve` waits, once `shutdown` resolved, for requests in flight (a large map still
/// downloading) before it returns anyway.
pub const SHUTDOWN_GRACE: Duration = Duration::from_secs(3);

const INDEX_HTML: &str = include_str!("../assets/index.html");
const APP_JS: &str = include_str!("../assets/app.js");
const STYLE_CSS: &str = include_str!("../assets/style.css");

/// The outline JSON of the last map asked for, with the map it was made from.
type OutlineCache = Arc<Mutex<Option<(Arc<MapResource>, Bytes)>>>;

/// Everything the handlers share.
#[derive(Clone)]
struct AppState {
    feed: DashboardFeed,
    outline_cache: OutlineCache,
    event_slots: Arc<Semaphore>,
    /// Turns `true` when `serve`'s shutdown future resolves: the SSE streams end on it.
    stopping: watch::Receiver<bool>,
}

/// Serves the dashboard on `listener` until `shutdown` resolves.
///
/// Then it stops accepting, ends every SSE stream, and waits at most [`SHUTDOWN_GRACE`] for the
/// requests in flight. Errors of single connections are logged, never returned: the only error is
/// one of the listener itself.
pub async fn serve(
    listener: tokio::net::TcpListener,
    feed: DashboardFeed,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let (stop_tx, stopping) = watch::channel(false);
    let state = AppState {
        feed,
        outline_cache: Arc::new(Mutex::new(None)),
        event_slots: Arc::new(Semaphore::new(MAX_EVENT_CLIENTS)),
        stopping: stopping.clone(),
    };
    if let Ok(addr) = listener.local_addr() {
        tracing::info!("dashboard on http://{addr}/");
    }
    let server = axum::serve(listener, router(state)).with_graceful_shutdown(async move {
        shutdown.await;
        let _ = stop_tx.send(true);
    });
    let mut grace = stopping;
    tokio::select! {
        result = server.into_future() => result,
        () = async move {
            let _ = grace.wait_for(|stop| *stop).await;
            tokio::time::sleep(SHUTDOWN_GRACE).await;
        } => {
            tracing::warn!("dashboard: requests still in flight after {SHUTDOWN_GRACE:?}, stopping anyway");
            Ok(())
        }
    }
}

/// The routes, with the headers every reply carries.
fn router(state: AppState) -> Router {
    Router::new()
        .route("/", get(index))
        .route("/index.html", get(index))
        .route("/app.js", get(app_js))
        .route("/style.css", get(style_css))
        .route("/api/status", get(api_status))
        .route("/api/map", get(api_map))
        .route("/api/events", get(sse::api_events))
        .fallback(not_found)
        .layer(axum::middleware::map_response(common_headers))
        .with_state(state)
}

/// The page may load only from this server: no CDN, no inline script, nothing framed.
const CONTENT_SECURITY_POLICY: &str = "default-src 'none'; script-src 'self'; style-src 'self'; \
     img-src 'self' data:; connect-src 'self'; base-uri 'none'; form-action 'none'; \
     frame-ancestors 'none'";

async fn common_headers(mut response: Response) -> Response {
    let headers = response.headers_mut();
    headers.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CONTENT_SECURITY_POLICY),
    );
    headers.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    headers.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    headers
        .entry(header::CACHE_CONTROL)
        .or_insert(HeaderValue::from_static("no-store"));
    response
}

/// A reply with a `{"error": text}` body.
fn error(status: StatusCode, text: &str) -> Response {
    let body = serde_json::json!({ "error": text }).to_string();
    (status, [(header::CONTENT_TYPE, "application/json")], body).into_response()
}

/// A JSON reply from bytes already made.
fn json(bytes: Bytes) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], bytes).into_response()
}

fn asset(content_type: &'static str, body: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

/// The page. A query string is ignored here (bookmarks, cache busting): the page has no
/// parameters.
async fn index() -> Response {
    asset("text/html; charset=utf-8", INDEX_HTML)
}

async fn app_js() -> Response {
    asset("text/javascript; charset=utf-8", APP_JS)
}

async fn style_css() -> Response {
    asset("text/css; charset=utf-8", STYLE_CSS)
}

async fn not_found() -> Response {
    error(StatusCode::NOT_FOUND, "not found")
}

/// Runs a serialisation on the blocking pool (a full map can be hundreds of megabytes).
async fn to_json_blocking<T, F>(value: Arc<T>, f: F) -> Response
where
    T: Send + Sync + 'static,
    F: FnOnce(&T) -> Result<Vec<u8>, vigna_wire::CodecError> + Send + 'static,
{
    match tokio::task::spawn_blocking(move || f(&value)).await {
        Ok(Ok(bytes)) => json(Bytes::from(bytes)),
        Ok(Err(e)) => {
            tracing::warn!("dashboard: {e}");
            error(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string())
        }
        Err(e) => {
            tracing::warn!("dashboard: serialisation task failed: {e}");
            error(StatusCode::INTERNAL_SERVER_ERROR, "serialisation failed")
        }
    }
}

async fn api_status(State(state): State<AppState>, RawQuery(raw): RawQuery) -> Response {
    if let Err(e) = query::no_params("/api/status", raw.as_deref()) {
        return error(StatusCode::BAD_REQUEST, &e.0);
    }
    let status = state.feed.status.borrow().clone();
    to_json_blocking(status, vigna_wire::to_json).await
}

async fn api_map(State(state): State<AppState>, RawQuery(raw): RawQuery) -> Response {
    let view = match query::map_view(raw.as_deref()) {
        Ok(view) => view,
        Err(e) => return error(StatusCode::BAD_REQUEST, &e.0),
    };
    let Some(map) = state.feed.map.borrow().clone() else {
        return error(StatusCode::NOT_FOUND, "no map yet");
    };
    match view {
        MapView::Full => to_json_blocking(map, vigna_wire::to_json).await,
        MapView::Outline => outline_json(&state, map).await,
    }
}

/// The outline JSON of `map`, from the cache when it was made from the same map.
async fn outline_json(state: &AppState, map: Arc<MapResource>) -> Response {
    if let Ok(cache) = state.outline_cache.lock()
        && let Some((cached_map, bytes)) = cache.as_ref()
        && Arc::ptr_eq(cached_map, &map)
    {
        return json(bytes.clone());
    }
    let made = {
        let map = map.clone();
        tokio::task::spawn_blocking(move || vigna_wire::to_json(&outline::outline(&map))).await
    };
    match made {
        Ok(Ok(bytes)) => {
            let bytes = Bytes::from(bytes);
            if let Ok(mut cache) = state.outline_cache.lock() {
                *cache = Some((map, bytes.clone()));
            }
            json(bytes)
        }
        Ok(Err(e)) => error(StatusCode::INTERNAL_SERVER_ERROR, &e.to_string()),
        Err(_) => error(StatusCode::INTERNAL_SERVER_ERROR, "serialisation failed"),
    }
}
