//! Strict query-string parsing for the API endpoints, and the `--http` flag's value.
//!
//! The endpoints take few or no parameters; anything they do not know is refused with a 400
//! rather than ignored, so a typo (`?veiw=outline`) does not silently return the full map.

use std::net::SocketAddr;

/// Which form of the map `/api/map` serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapView {
    /// Everything, exactly as `vigna_wire::to_json` gives the [`vigna_wire::messages::MapResource`].
    Full,
    /// Meshes, occupancy cells and terrain heights left out (see [`crate::outline::outline`]).
    Outline,
}

/// Why a query string was refused: the text goes into the 400 reply's JSON body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QueryError(pub String);

/// The `(key, value)` pairs of a raw query string, `?` already removed. Empty pieces
/// (`a=1&&b=2`, a trailing `&`) are skipped; a piece without `=` has an empty value.
fn pairs(raw: &str) -> impl Iterator<Item = (&str, &str)> {
    raw.split('&')
        .filter(|piece| !piece.is_empty())
        .map(|piece| piece.split_once('=').unwrap_or((piece, "")))
}

/// The view `/api/map` was asked for: no query or `view=full` is [`MapView::Full`],
/// `view=outline` is [`MapView::Outline`]; any other key or value, or `view` twice, is an error.
pub fn map_view(raw: Option<&str>) -> Result<MapView, QueryError> {
    let mut view = None;
    for (key, value) in pairs(raw.unwrap_or("")) {
        if key != "view" {
            return Err(QueryError(format!(
                "unknown query parameter {:?}: /api/map takes only view=full or view=outline",
                truncate(key)
            )));
        }
        if view.is_some() {
            return Err(QueryError("view given more than once".to_owned()));
        }
        view = Some(match value {
            "full" => MapView::Full,
            "outline" => MapView::Outline,
            other => {
                return Err(QueryError(format!(
                    "unknown view {:?}: expected full or outline",
                    truncate(other)
                )));
            }
        });
    }
    Ok(view.unwrap_or(MapView::Full))
}

/// Checks that an endpoint taking no parameters got none.
pub fn no_params(endpoint: &str, raw: Option<&str>) -> Result<(), QueryError> {
    match pairs(raw.unwrap_or("")).next() {
        None => Ok(()),
        Some((key, _)) => Err(QueryError(format!(
            "{endpoint} takes no query parameters (got {:?})",
            truncate(key)
        ))),
    }
}

/// At most 64 characters of something a client sent, for an error message.
fn truncate(s: &str) -> &str {
    match s.char_indices().nth(64) {
        Some((at, _)) => &s[..at],
        None => s,
    }
}

/// The `--http` flag's default: loopback only.
pub const DEFAULT_HTTP_ADDR: &str = "127.0.0.1:8080";

/// Reads the `--http` flag: `off` (any case) disables the dashboard (`None`), anything else
/// must be a socket address such as `127.0.0.1:8080` or `[::1]:8080`.
pub fn parse_http_flag(value: &str) -> Result<Option<SocketAddr>, String> {
    let value = value.trim();
    if value.eq_ignore_ascii_case("off") {
        return Ok(None);
    }
    value.parse::<SocketAddr>().map(Some).map_err(|e| {
        format!("--http {value:?}: {e}: expected ADDRESS:PORT (like {DEFAULT_HTTP_ADDR}) or off")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn map_views() {
        assert_eq!(map_view(None), Ok(MapView::Full));
        assert_eq!(map_view(Some("")), Ok(MapView::Full));
        assert_eq!(map_view(Some("view=full")), Ok(MapView::Full));
        assert_eq!(map_view(Some("view=outline")), Ok(MapView::Outline));
        assert_eq!(map_view(Some("view=outline&")), Ok(MapView::Outline));
    }

    #[test]
    fn bad_map_queries() {
        for bad in [
            "view=mesh",
            "view",
            "veiw=outline",
            "view=outline&view=full",
            "view=outline&x=1",
            "=",
            "view=%6Futline",
        ] {
            assert!(map_view(Some(bad)).is_err(), "{bad:?} accepted");
        }
        let long = format!("{}=1", "k".repeat(10_000));
        let err = map_view(Some(&long)).expect_err("long key refused");
        assert!(
            err.0.len() < 200,
            "error message echoes too much: {}",
            err.0.len()
        );
    }

    #[test]
    fn no_params_endpoints() {
        assert!(no_params("/api/status", None).is_ok());
        assert!(no_params("/api/status", Some("")).is_ok());
        assert!(no_params("/api/status", Some("&")).is_ok());
        assert!(no_params("/api/status", Some("format=json")).is_err());
    }

    #[test]
    fn truncate_is_char_safe() {
        let s = "é".repeat(100);
        assert_eq!(truncate(&s).chars().count(), 64);
        assert_eq!(truncate("abc"), "abc");
    }

    #[test]
    fn http_flag() {
        assert_eq!(
            parse_http_flag(DEFAULT_HTTP_ADDR),
            Ok(Some(SocketAddr::from(([127, 0, 0, 1], 8080))))
        );
        assert_eq!(parse_http_flag("off"), Ok(None));
        assert_eq!(parse_http_flag("OFF"), Ok(None));
        assert!(parse_http_flag("[::1]:9000").is_ok_and(|a| a.is_some()));
        assert!(parse_http_flag("localhost").is_err());
        assert!(parse_http_flag("127.0.0.1").is_err());
        assert!(parse_http_flag("").is_err());
    }

    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

        /// Hostile input: any query string gets an answer, and an error that echoes at most a
        /// short, single-line piece of what was sent.
        #[test]
        fn arbitrary_queries_never_panic(raw in "\\PC{0,200}|(view=[a-z]{0,8}&?){0,4}") {
            for r in [map_view(Some(&raw)).map(|_| ()), no_params("/api/status", Some(&raw))] {
                if let Err(QueryError(msg)) = r {
                    // At most 64 characters echoed, each at most 10 once escaped.
                    prop_assert!(msg.len() < 1024, "{}", msg.len());
                    prop_assert!(!msg.contains('\n'));
                }
            }
        }

        #[test]
        fn arbitrary_http_flags_never_panic(value in "\\PC{0,60}") {
            if let Err(e) = parse_http_flag(&value) {
                prop_assert!(e.starts_with("--http "));
            }
        }
    }
}
