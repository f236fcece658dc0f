//! Rerun's SDK as this crate uses it: `re_sdk`, with the archetypes and components at its root
//! as the `rerun` facade re-exports them — without the facade, whose catalog client brings a TLS
//! stack and a C build (aws-lc-sys) into every build (docs/design.md#crates).

pub use re_sdk::*;
pub use re_sdk_types::AnyValues;
pub use re_sdk_types::archetypes::*;
pub use re_sdk_types::blueprint::archetypes as blueprint_archetypes;
pub use re_sdk_types::components;
pub use re_sdk_types::components::{Color, MediaType, TextLogLevel};
pub use re_sdk_types::datatypes;
