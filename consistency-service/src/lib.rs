//! # consistency-service
//!
//! The Consistency-IL filter as a JSON Lines service (protocol version [`PROTOCOL_VERSION`]), so
//! imitation-learning systems in any language can use the filter; `consistency-il filter` runs
//! it. The reference is `docs/protocol.md`, with a JSON Schema per request and response under
//! `docs/protocol/schemas/`. The crate depends on `consistency-core` only (among the project's
//! crates), and holds the project's one dotted-settings engine ([`Overrides`]), which the
//! harness uses for its run settings too.
//!
//! One request per input line, one response per output line, in order. Ops: `insert` (store a
//! trusted segment), `decide` (decide a segment; `"admit":true` also resolves and stores it, the
//! core's [`ConsistencyFilter::admit`](consistency_core::ConsistencyFilter::admit)), `seed_demo` (store a bootstrap demo in windows of
//! `segment_len`), `filter_episode` (the core's [`ConsistencyFilter::filter_episode`](consistency_core::ConsistencyFilter::filter_episode): cut every
//! expert block, decide, resolve, store), `save`/`load` (the memory as a [`MemorySnapshot`](consistency_core::MemorySnapshot) JSON
//! file) and `stats`. Every action buffer, in requests and responses, is rows of action values
//! (`[[..], [..]]`). Every request may carry an `"id"` (any JSON value), echoed in its response,
//! and a `"version"`, which must be the service's. A line that is not UTF-8, not JSON or not a valid
//! request gets `{"error":"...","line":N}` (with the `id` when one could be read) and the stream
//! goes on; a rejected request changes nothing (the memory is created by the first request that
//! stores a segment, with that request's embedding dimension).

mod limits;
mod overrides;
mod service;
mod settings;
mod wire;

pub use limits::{MAX_LINE_BYTES, MAX_STEPS, MAX_WIDTH};
pub use overrides::{OverrideError, Overrides};
pub use service::FilterService;
pub use settings::{EncoderKind, FilterSettings, ServiceError};
pub use wire::PROTOCOL_VERSION;
