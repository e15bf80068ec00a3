//! Who may talk to the server: the Host allowlist (DNS rebinding), the same-origin rule (a web
//! page the user visits must not drive or read the server, WebSocket included), the bearer
//! token on every `/api` route when one is set, and the security headers of every answer.
//!
//! Host: an IP literal (any: a rebinding attack needs a DNS name), `localhost`, or a name
//! given with `--allow-host`. Origin (sent by browsers on cross-origin and module requests and
//! on WebSocket upgrades): absent, or exactly `http://<Host>` / `https://<Host>`.

use std::net::IpAddr;
use std::sync::Arc;

use axum::http::{HeaderMap, HeaderName, HeaderValue, Uri, header};

/// The security headers every answer carries.
pub const SECURITY_HEADERS: [(HeaderName, &str); 5] = [
    (
        header::CONTENT_SECURITY_POLICY,
        // The page loads its own modules and styles, opens its own WebSocket and draws on
        // canvases; nothing else. `frame-ancestors 'none'`: it cannot be framed.
        "default-src 'self'; img-src 'self' data:; connect-src 'self'; object-src 'none'; \
         base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
    ),
    (header::X_FRAME_OPTIONS, "DENY"),
    (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
    (header::REFERRER_POLICY, "no-referrer"),
    (
        HeaderName::from_static("cross-origin-resource-policy"),
        "same-origin",
    ),
];

/// Marks a request that arrived over a socket (`server::run`), where HTTP/1.1 requires a Host.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FromSocket;

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// The Host header names a host this server does not answer for.
    Host {
        /// What it said.
        host: String,
        /// What is allowed.
        allowed: String,
    },
    /// A Host header that is not an ASCII host name, or none on an HTTP/1.1 request from a
    /// socket (RFC 9112 §3.2: 400).
    BadHost(&'static str),
    /// A cross-origin request (foreign or `null` Origin, or an Origin with no Host to compare).
    Origin,
    /// Missing or wrong token.
    Token,
}

/// The access rules of one server.
#[derive(Debug, Clone, Default)]
pub struct Access {
    /// Extra host names (`--allow-host`), lower case.
    names: Vec<String>,
    /// Bearer token required on `/api`, if any.
    token: Option<Arc<str>>,
}

/// The host part of a `Host` / authority value (`[::1]:8080` → `::1`, `a.b:80` → `a.b`).
fn host_name(authority: &str) -> &str {
    if let Some(rest) = authority.strip_prefix('[') {
        return rest.split(']').next().unwrap_or("");
    }
    authority.rsplit_once(':').map_or(authority, |(h, p)| {
        if p.chars().all(|c| c.is_ascii_digit()) {
            h
        } else {
            authority
        }
    })
}

fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

impl Access {
    /// Rules allowing `names` besides IP literals and `localhost`, with an optional token.
    pub fn new(names: &[String], token: Option<String>) -> Self {
        Self {
            names: names
                .iter()
                .map(|n| n.trim().to_ascii_lowercase())
                .collect(),
            token: token.map(Into::into),
        }
    }

    /// The token, if one is set.
    pub fn token(&self) -> Option<&str> {
        self.token.as_deref()
    }

    /// The allowed hosts in words.
    pub fn allowed_hosts(&self) -> String {
        let mut out = vec!["an IP address".to_string(), "localhost".to_string()];
        out.extend(self.names.iter().cloned());
        format!("{} (add names with --allow-host)", out.join(", "))
    }

    fn host_allowed(&self, name: &str) -> bool {
        let name = name.trim_end_matches('.').to_ascii_lowercase();
        name.parse::<IpAddr>().is_ok()
            || name == "localhost"
            || name.ends_with(".localhost")
            || self.names.contains(&name)
    }

    /// Checks one request: Host, Origin, and (for `/api`) the token. `host_required`: the
    /// request came over a socket as HTTP/1.1, where a Host header is mandatory (in-process
    /// requests, in tests, carry none).
    pub fn check(
        &self,
        uri: &Uri,
        headers: &HeaderMap,
        host_required: bool,
    ) -> Result<(), Refusal> {
        let host = match headers.get(header::HOST) {
            None if host_required => return Err(Refusal::BadHost("a Host header is required")),
            None => None,
            Some(v) => match v.to_str() {
                Ok(h) if h.is_ascii() && !h.is_empty() => Some(h),
                _ => {
                    return Err(Refusal::BadHost(
                        "the Host header is not an ASCII host name",
                    ));
                }
            },
        };
        if let Some(h) = host
            && !self.host_allowed(host_name(h))
        {
            return Err(Refusal::Host {
                host: h.to_string(),
                allowed: self.allowed_hosts(),
            });
        }
        if let Some(origin) = headers.get(header::ORIGIN) {
            // Same-origin means "the Origin names the Host": without a Host there is nothing to
            // compare with, so a request that carries an Origin is refused.
            let origin = origin.to_str().unwrap_or("null");
            let same = origin
                .strip_prefix("http://")
                .or_else(|| origin.strip_prefix("https://"))
                .zip(host)
                .is_some_and(|(o, h)| o.eq_ignore_ascii_case(h));
            if !same {
                return Err(Refusal::Origin);
            }
        }
        if let Some(token) = &self.token
            && uri.path().starts_with("/api")
        {
            let bearer = headers
                .get(header::AUTHORIZATION)
                .and_then(|v| v.to_str().ok())
                .and_then(|v| v.strip_prefix("Bearer "))
                .map(|t| std::borrow::Cow::Borrowed(t.as_bytes()));
            // A link (CSV download) and a WebSocket cannot set a header: `?token=` works too,
            // percent-encoded as the page sends it (`encodeURIComponent`).
            let query = uri
                .query()
                .and_then(|q| q.split('&').find_map(|kv| kv.strip_prefix("token=")))
                .map(|t| std::borrow::Cow::from(percent_encoding::percent_decode_str(t)));
            let ok = bearer
                .or(query)
                .is_some_and(|t| constant_time_eq(&t, token.as_bytes()));
            if !ok {
                return Err(Refusal::Token);
            }
        }
        Ok(())
    }
}

/// Adds the security headers to `headers` (keeps any already set).
pub fn add_security_headers(headers: &mut HeaderMap) {
    for (name, value) in SECURITY_HEADERS {
        headers
            .entry(name)
            .or_insert(HeaderValue::from_static(value));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(host: Option<&str>, origin: Option<&str>, auth: Option<&str>) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in [
            (header::HOST, host),
            (header::ORIGIN, origin),
            (header::AUTHORIZATION, auth),
        ] {
            if let Some(v) = v {
                h.insert(k, HeaderValue::from_str(v).unwrap());
            }
        }
        h
    }

    impl Access {
        /// An in-process request's check (no Host required).
        fn check_in(&self, uri: &Uri, headers: &HeaderMap) -> Result<(), Refusal> {
            self.check(uri, headers, false)
        }
    }

    #[test]
    fn hosts_and_origins() {
        let a = Access::new(&["lab.example".into()], None);
        let api: Uri = "/api/gains".parse().unwrap();
        for host in [
            "127.0.0.1:8080",
            "localhost:8080",
            "[::1]:8080",
            "10.0.0.5",
            "LAB.example:80",
        ] {
            assert_eq!(
                a.check_in(&api, &req(Some(host), None, None)),
                Ok(()),
                "{host}"
            );
        }
        for host in [
            "evil.example:8080",
            "127.0.0.1.nip.io",
            "localhost.evil.com",
        ] {
            assert!(
                matches!(
                    a.check_in(&api, &req(Some(host), None, None)),
                    Err(Refusal::Host { .. })
                ),
                "{host}"
            );
        }
        let h = Some("127.0.0.1:8080");
        assert_eq!(
            a.check_in(&api, &req(h, Some("http://127.0.0.1:8080"), None)),
            Ok(())
        );
        for origin in [
            "http://evil.example:8080",
            "http://127.0.0.1:3000",
            "null",
            "file://",
        ] {
            assert_eq!(
                a.check_in(&api, &req(h, Some(origin), None)),
                Err(Refusal::Origin),
                "{origin}"
            );
        }
    }

    #[test]
    fn a_bad_or_missing_host_is_400_and_never_skips_the_origin_check() {
        let a = Access::new(&[], None);
        let api: Uri = "/api/gains".parse().unwrap();
        let mut h = HeaderMap::new();
        h.insert(
            header::HOST,
            HeaderValue::from_bytes(b"\xc3\xa9vil").unwrap(),
        );
        h.insert(
            header::ORIGIN,
            HeaderValue::from_static("http://evil.example"),
        );
        assert!(matches!(a.check(&api, &h, false), Err(Refusal::BadHost(_))));
        // No Host on a socket's HTTP/1.1 request: 400.
        assert!(matches!(
            a.check(&api, &HeaderMap::new(), true),
            Err(Refusal::BadHost(_))
        ));
        // No Host in process, but a foreign Origin: nothing to compare it with, refused.
        assert_eq!(
            a.check_in(&api, &req(None, Some("http://evil.example"), None)),
            Err(Refusal::Origin)
        );
        assert_eq!(a.check_in(&api, &req(None, None, None)), Ok(()));
    }

    #[test]
    fn a_token_with_url_special_characters_works_percent_encoded_in_the_query() {
        let token = "a+b/c= d";
        let a = Access::new(&[], Some(token.into()));
        let h = Some("127.0.0.1:8080");
        let enc: Uri = "/api/stream?token=a%2Bb%2Fc%3D%20d".parse().unwrap();
        assert_eq!(a.check_in(&enc, &req(h, None, None)), Ok(()));
        let raw_plus: Uri = "/api/stream?token=a+b%2Fc%3D%20d".parse().unwrap();
        assert_eq!(
            a.check_in(&raw_plus, &req(h, None, None)),
            Ok(()),
            "+ is not a space here"
        );
        let wrong: Uri = "/api/stream?token=a%2Bb".parse().unwrap();
        assert_eq!(a.check_in(&wrong, &req(h, None, None)), Err(Refusal::Token));
        assert_eq!(
            a.check_in(
                &"/api/state".parse().unwrap(),
                &req(h, None, Some("Bearer a+b/c= d"))
            ),
            Ok(())
        );
    }

    #[test]
    fn token_on_every_api_route_but_not_the_page() {
        let a = Access::new(&[], Some("s3cret".into()));
        let h = Some("127.0.0.1:8080");
        let get: Uri = "/api/state".parse().unwrap();
        assert_eq!(a.check_in(&get, &req(h, None, None)), Err(Refusal::Token));
        assert_eq!(
            a.check_in(&get, &req(h, None, Some("Bearer nope"))),
            Err(Refusal::Token)
        );
        assert_eq!(
            a.check_in(&get, &req(h, None, Some("Bearer s3cret"))),
            Ok(())
        );
        let ws: Uri = "/api/stream?token=s3cret".parse().unwrap();
        assert_eq!(a.check_in(&ws, &req(h, None, None)), Ok(()));
        let page: Uri = "/js/app.js".parse().unwrap();
        assert_eq!(a.check_in(&page, &req(h, None, None)), Ok(()));
    }
}
