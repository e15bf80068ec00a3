//! What the document says of every operation: the answers the middleware can give, the bearer
//! token, and the WebSocket upgrade of `/api/stream`.

use utoipa::Modify;
use utoipa::openapi::path::{Operation, ParameterBuilder, ParameterIn, PathItem};
use utoipa::openapi::schema::{ObjectBuilder, Type};
use utoipa::openapi::{ContentBuilder, Ref, RefOr, Required, Response, ResponseBuilder};

use crate::server::http::error::BODY_LIMIT;

/// An error answer with the [`FieldError`](crate::server::protocol::FieldError) body.
pub fn error_response(description: &str) -> Response {
    ResponseBuilder::new()
        .description(description)
        .content(
            "application/json",
            ContentBuilder::new()
                .schema(Some(Ref::from_schema_name("FieldError")))
                .build(),
        )
        .build()
}

/// Adds the answers the middleware gives to every operation: 413 (body over the limit), 408
/// (timeout), 421 (foreign Host), 403 (cross-origin) and 401 (token, when one is set). Handler-specific statuses are in each `#[utoipa::path]`.
pub struct Statuses;

impl Modify for Statuses {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        use utoipa::openapi::security::{
            Http, HttpAuthScheme, SecurityRequirement, SecurityScheme,
        };
        doc.components
            .get_or_insert_with(Default::default)
            .add_security_scheme(
                "bearer",
                SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
            );
        for (path, item) in doc.paths.paths.iter_mut() {
            let stream = path == "/api/stream";
            if stream && let Some(op) = item.get.as_mut() {
                websocket_upgrade(op);
            }
            for (op, mutating) in operations(item) {
                let mut add = |code: &str, description: String| {
                    op.responses
                        .responses
                        .entry(code.to_string())
                        .or_insert_with(|| RefOr::T(error_response(&description)));
                };
                add(
                    "413",
                    format!("The request body exceeds {BODY_LIMIT} bytes."),
                );
                if !stream {
                    add("408", "The request timed out.".into());
                }
                add(
                    "421",
                    "The Host header names a host this server does not answer for (an IP address, localhost and --allow-host names are answered).".into(),
                );
                add(
                    "403",
                    "Cross-origin request (its Origin is not the server's own).".into(),
                );
                let _ = mutating;
                // Only when the server was started with a token (non-loopback bind);
                // `require_token` drops the "none" alternative in that server's document.
                op.security = Some(vec![
                    SecurityRequirement::default(),
                    SecurityRequirement::new("bearer", Vec::<String>::new()),
                ]);
                add(
                    "401",
                    "A bearer token is required (the server was started with one) and was missing or wrong.".into(),
                );
            }
        }
    }
}

/// The document of a server started with a token: the bearer is required, not optional, on
/// every mutating operation.
pub fn require_token(doc: &mut utoipa::openapi::OpenApi) {
    use utoipa::openapi::security::SecurityRequirement;
    for item in doc.paths.paths.values_mut() {
        for (op, _) in operations(item) {
            if let Some(security) = op.security.as_mut() {
                security.retain(|r| *r != SecurityRequirement::default());
            }
        }
    }
}

/// `GET /api/stream` is a WebSocket upgrade (RFC 6455): the handshake headers are required,
/// and a plain GET is answered 400 with a plain-text reason.
fn websocket_upgrade(op: &mut Operation) {
    let header = |name: &str, schema: ObjectBuilder, description: &str| {
        ParameterBuilder::new()
            .name(name)
            .parameter_in(ParameterIn::Header)
            .required(Required::True)
            .description(Some(description))
            .schema(Some(schema.schema_type(Type::String)))
            .build()
    };
    let one = |v: &str| ObjectBuilder::new().enum_values(Some([v.to_string()]));
    op.parameters.get_or_insert_with(Vec::new).extend([
        header("Connection", one("Upgrade"), "Must include `Upgrade`."),
        header("Upgrade", one("websocket"), "The protocol to switch to."),
        header("Sec-WebSocket-Version", one("13"), "RFC 6455 version."),
        header(
            "Sec-WebSocket-Key",
            ObjectBuilder::new(),
            "Base64 of 16 random bytes (RFC 6455; not checked beyond being present).",
        ),
    ]);
    op.responses
        .responses
        .entry("400".into())
        .or_insert_with(|| {
            RefOr::T(
                ResponseBuilder::new()
                    .description(
                        "Not a WebSocket upgrade request (a plain GET); the body says why.",
                    )
                    .content(
                        "text/plain",
                        ContentBuilder::new()
                            .schema(Some(ObjectBuilder::new().schema_type(Type::String)))
                            .build(),
                    )
                    .build(),
            )
        });
}

/// The operations of `item`, each with whether its method is mutating.
fn operations(item: &mut PathItem) -> impl Iterator<Item = (&mut Operation, bool)> {
    [
        (&mut item.get, false),
        (&mut item.head, false),
        (&mut item.options, false),
        (&mut item.put, true),
        (&mut item.post, true),
        (&mut item.delete, true),
        (&mut item.patch, true),
        (&mut item.trace, true),
    ]
    .into_iter()
    .filter_map(|(op, mutating)| op.as_mut().map(|op| (op, mutating)))
}
