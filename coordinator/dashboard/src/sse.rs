//! `/api/events`: the live feed as server-sent events.
//!
//! On connect a client gets the current `map` event (`{"version", "hash"}`, both `null` before
//! the first map) and the current `status` event (the [`FleetStatus`] JSON). After that, a
//! `status` event whenever the status changes, at most [`crate::STATUS_EVENTS_PER_S`] a second
//! (changes in between are coalesced: the client gets the latest), and a `map` event whenever the
//! map changes. The stream ends when the server shuts down or the status sender is gone.

use std::collections::VecDeque;
use std::convert::Infallible;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{RawQuery, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use tokio::sync::{OwnedSemaphorePermit, watch};
use tokio::time::Instant;
use vigna_wire::messages::{FleetStatus, MapResource};

use crate::{AppState, STATUS_EVENTS_PER_S, error, query};

/// The shortest time between two `status` events to one client.
const MIN_STATUS_INTERVAL: Duration = Duration::from_millis(1000 / STATUS_EVENTS_PER_S as u64);

pub(crate) async fn api_events(State(state): State<AppState>, RawQuery(raw): RawQuery) -> Response {
    if let Err(e) = query::no_params("/api/events", raw.as_deref()) {
        return error(StatusCode::BAD_REQUEST, &e.0);
    }
    let Ok(permit) = state.event_slots.clone().try_acquire_owned() else {
        return error(
            StatusCode::SERVICE_UNAVAILABLE,
            "too many dashboard clients connected",
        );
    };
    let mut client = Client {
        status: state.feed.status.clone(),
        map: state.feed.map.clone(),
        map_open: true,
        stopping: state.stopping.clone(),
        queue: VecDeque::new(),
        next_status_at: Instant::now(),
        _permit: permit,
    };
    // The current state first, then only changes.
    let map = client.map.borrow_and_update().clone();
    client.queue.push_back(map_event(map.as_deref()));
    let status = client.status.borrow_and_update().clone();
    client.push_status(&status);

    let stream = futures_util::stream::unfold(client, Client::next);
    Sse::new(stream)
        .keep_alive(KeepAlive::new().interval(Duration::from_secs(15)))
        .into_response()
}

/// One connected SSE client's state.
struct Client {
    status: watch::Receiver<Arc<FleetStatus>>,
    map: watch::Receiver<Option<Arc<MapResource>>>,
    /// False once the map sender is gone: only status events from then on.
    map_open: bool,
    stopping: watch::Receiver<bool>,
    /// Events made but not yet sent.
    queue: VecDeque<Event>,
    /// The earliest time the next `status` event may go out.
    next_status_at: Instant,
    /// Held while connected: counts against [`crate::MAX_EVENT_CLIENTS`].
    _permit: OwnedSemaphorePermit,
}

impl Client {
    /// The next event, or `None` to end the stream.
    async fn next(mut self) -> Option<(Result<Event, Infallible>, Self)> {
        loop {
            if let Some(event) = self.queue.pop_front() {
                return Some((Ok(event), self));
            }
            if *self.stopping.borrow() {
                return None;
            }
            tokio::select! {
                _ = self.stopping.changed() => return None,
                changed = self.status.changed() => {
                    if changed.is_err() {
                        return None;
                    }
                    // Throttle: wait out the interval, then send whatever is latest.
                    tokio::select! {
                        _ = self.stopping.changed() => return None,
                        () = tokio::time::sleep_until(self.next_status_at) => {}
                    }
                    let status = self.status.borrow_and_update().clone();
                    self.push_status(&status);
                }
                changed = self.map.changed(), if self.map_open => {
                    if changed.is_err() {
                        self.map_open = false;
                        continue;
                    }
                    let map = self.map.borrow_and_update().clone();
                    self.queue.push_back(map_event(map.as_deref()));
                }
            }
        }
    }

    fn push_status(&mut self, status: &FleetStatus) {
        self.next_status_at = Instant::now() + MIN_STATUS_INTERVAL;
        match vigna_wire::to_json(status) {
            Ok(bytes) => match String::from_utf8(bytes) {
                Ok(text) => self
                    .queue
                    .push_back(Event::default().event("status").data(text)),
                Err(e) => tracing::warn!("dashboard: status JSON is not UTF-8: {e}"),
            },
            Err(e) => tracing::warn!("dashboard: {e}"),
        }
    }
}

/// The `map` event: the map's version and hash only (the page fetches the outline itself).
fn map_event(map: Option<&MapResource>) -> Event {
    let body = serde_json::json!({
        "version": map.map(|m| m.map.version),
        "hash": map.map(|m| m.hash.as_str()),
    });
    Event::default().event("map").data(body.to_string())
}
