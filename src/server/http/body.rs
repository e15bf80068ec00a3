//! Reading request bodies: an optional JSON body, an empty one, a JSON object.

use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::BytesRejection;
use axum::http::StatusCode;
use serde_json::{Map, Value, json};

use crate::server::http::error::{ApiError, FieldError};

/// A handler's answer: JSON, or an error with its status.
pub(crate) type ApiResult<T> = Result<Json<T>, ApiError>;

/// The body as a JSON object.
pub(crate) fn object(body: &Value) -> Result<&Map<String, Value>, FieldError> {
    body.as_object()
        .ok_or_else(|| FieldError::general("the body must be a JSON object"))
}

/// Parses an optional JSON body (empty = `{}`).
pub(crate) fn json_body(body: Result<Bytes, BytesRejection>) -> Result<Value, ApiError> {
    let bytes = body.map_err(|e| {
        if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
            ApiError::TooLarge
        } else {
            ApiError::BadRequest(FieldError::general(format!("could not read the body: {e}")))
        }
    })?;
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return Ok(json!({}));
    }
    serde_json::from_slice(&bytes)
        .map_err(|e| ApiError::BadRequest(FieldError::general(format!("malformed JSON: {e}"))))
}

/// The optional body of a command that takes no arguments: nothing, `{}` (or `null`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(max_properties = 0)]
pub struct NoBody {}

/// An empty body, `{}` or `null`.
pub(crate) fn no_body(body: Result<Bytes, BytesRejection>) -> Result<(), ApiError> {
    let v = json_body(body)?;
    if v.is_null() {
        return Ok(());
    }
    match object(&v) {
        Ok(o) if o.is_empty() => Ok(()),
        Ok(o) => {
            let k = o.keys().next().cloned().unwrap_or_default();
            Err(ApiError::Unprocessable(FieldError::new(
                &k,
                format!("unknown field {k:?}"),
                "no body",
            )))
        }
        Err(e) => Err(ApiError::Unprocessable(e)),
    }
}
