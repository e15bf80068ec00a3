//! The HTTP plumbing every API area uses: shared state, body readers, errors, the Host /
//! Origin / token rules, the embedded dashboard files, the one bounded, streamed path of large
//! answers and the OpenAPI document's shared parts. Nothing here handles an API request.

pub(crate) mod access;
pub(crate) mod assets;
pub(crate) mod body;
pub(crate) mod error;
pub(crate) mod large;
pub(crate) mod openapi;
pub(crate) mod settings_schema;
pub(crate) mod state;
