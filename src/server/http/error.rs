//! `ApiError`: every way a request can fail, mapped to a status and the JSON [`FieldError`]
//! body. Internal faults answer 500 with a generic message and are logged, never 200 + null.

use axum::Json;
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};

use serde::Serialize;
use utoipa::ToSchema;

use crate::settings::SettingsError;

/// A rejected request: 4xx with a JSON body naming the field and its allowed range.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct FieldError {
    /// What is wrong.
    pub error: String,
    /// The offending field, if the error concerns one.
    pub field: Option<String>,
    /// The allowed values.
    pub allowed: Option<String>,
}

impl FieldError {
    /// An error about `field` with its allowed values.
    pub fn new(field: &str, error: impl Into<String>, allowed: impl Into<String>) -> Self {
        Self {
            error: error.into(),
            field: Some(field.to_string()),
            allowed: Some(allowed.into()),
        }
    }

    /// An error that concerns no single field.
    pub fn general(error: impl Into<String>) -> Self {
        Self {
            error: error.into(),
            field: None,
            allowed: None,
        }
    }
}

impl From<SettingsError> for FieldError {
    fn from(e: SettingsError) -> Self {
        Self {
            error: e.message,
            field: (!e.field.is_empty()).then_some(e.field),
            allowed: (!e.allowed.is_empty()).then_some(e.allowed),
        }
    }
}

/// Largest request body accepted [bytes].
pub const BODY_LIMIT: usize = 16 * 1024;

/// A failed request.
#[derive(Debug)]
pub enum ApiError {
    /// Malformed request (bad JSON, bad query).
    BadRequest(FieldError),
    /// Well-formed but invalid (type, range, unknown field).
    Unprocessable(FieldError),
    /// No such resource (e.g. a run id the notebook does not have).
    NotFound(FieldError),
    /// Not allowed in the current state.
    Conflict(FieldError),
    /// Body too large.
    TooLarge,
    /// Missing or wrong token.
    Unauthorized,
    /// Cross-origin request (foreign or `null` Origin).
    Forbidden,
    /// The Host header names a host this server does not answer for (DNS rebinding).
    MisdirectedHost {
        /// The Host it named.
        host: String,
        /// The allowed hosts.
        allowed: String,
    },
    /// Too many expensive requests at once; retry after this many seconds.
    TooMany(u64),
    /// `limit` answers of one kind (`what`) are being sent already; retry after `retry` s.
    Saturated {
        /// What is limited (plural).
        what: &'static str,
        /// How many may be in flight.
        limit: usize,
        /// `Retry-After` [s].
        retry: u64,
    },
    /// The loop did not answer (queue full or stopped).
    Unavailable(&'static str),
    /// A bug on our side; the message is logged, the client gets a generic one.
    Internal(String),
}

impl From<SettingsError> for ApiError {
    fn from(e: SettingsError) -> Self {
        Self::Unprocessable(e.into())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, body) = match self {
            Self::BadRequest(e) => (StatusCode::BAD_REQUEST, e),
            Self::Unprocessable(e) => (StatusCode::UNPROCESSABLE_ENTITY, e),
            Self::NotFound(e) => (StatusCode::NOT_FOUND, e),
            Self::Conflict(e) => (StatusCode::CONFLICT, e),
            Self::TooLarge => (
                StatusCode::PAYLOAD_TOO_LARGE,
                FieldError::general(format!("request body exceeds {BODY_LIMIT} bytes")),
            ),
            Self::Unauthorized => (
                StatusCode::UNAUTHORIZED,
                FieldError::new(
                    "Authorization",
                    "a valid bearer token is required",
                    "Authorization: Bearer <token>",
                ),
            ),
            Self::Forbidden => (
                StatusCode::FORBIDDEN,
                FieldError::new(
                    "Origin",
                    "cross-origin requests are not allowed",
                    "no Origin, or the server's own origin",
                ),
            ),
            Self::MisdirectedHost { host, allowed } => (
                StatusCode::MISDIRECTED_REQUEST,
                FieldError::new(
                    "Host",
                    format!("this server does not answer for host {host:?}"),
                    allowed,
                ),
            ),
            Self::TooMany(retry) => {
                return too_many(
                    FieldError::general(format!(
                        "too many requests of this kind at once; retry in {retry} s"
                    )),
                    retry,
                );
            }
            Self::Saturated { what, limit, retry } => {
                return too_many(
                    FieldError {
                        error: format!("{limit} {what} are being sent already; retry in {retry} s"),
                        field: None,
                        allowed: Some(format!("at most {limit} at once")),
                    },
                    retry,
                );
            }
            Self::Unavailable(why) => (StatusCode::SERVICE_UNAVAILABLE, FieldError::general(why)),
            Self::Internal(why) => {
                tracing::error!("internal error answering a request: {why}");
                (
                    StatusCode::INTERNAL_SERVER_ERROR,
                    FieldError::general("internal server error (logged)"),
                )
            }
        };
        (status, Json(body)).into_response()
    }
}

/// 429 with `body` and `Retry-After: retry`.
fn too_many(body: FieldError, retry: u64) -> Response {
    let mut res = (StatusCode::TOO_MANY_REQUESTS, Json(body)).into_response();
    res.headers_mut()
        .insert(header::RETRY_AFTER, header::HeaderValue::from(retry));
    res
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn internal_errors_are_500_json_without_the_detail() {
        let res = ApiError::Internal("secret detail".into()).into_response();
        assert_eq!(res.status(), StatusCode::INTERNAL_SERVER_ERROR);
        let body = axum::body::to_bytes(res.into_body(), 1 << 16)
            .await
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert!(v["error"].as_str().unwrap().contains("internal"));
        assert!(!String::from_utf8_lossy(&body).contains("secret"));
    }
}
