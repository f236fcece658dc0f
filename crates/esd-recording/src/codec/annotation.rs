//! Expert annotations: `esd.DissectionAnnotation`, JSON in every recording encoding.

use serde_json::{Value, json};

use crate::messages::Message;
use esd_core::annotation::DissectionAnnotation;

use super::wire::MessageForm;
use super::wire::json::{self as wj, JsonForm};
use super::{DecodeError, MessageKind};

impl MessageForm for DissectionAnnotation {
    const KIND: MessageKind = MessageKind::Annotation;

    fn into_message(self) -> Result<Message, DecodeError> {
        Ok(Message::Annotation(self))
    }

    fn from_message(message: &Message) -> Option<Self> {
        match message {
            Message::Annotation(a) => Some(a.clone()),
            _ => None,
        }
    }
}

/// Polylines of at least `min_points` points `[x, y]`.
fn points_list(min_points: usize) -> Value {
    json!({
        "type": "array",
        "items": {
            "type": "array",
            "minItems": min_points,
            "items": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
        }
    })
}

impl JsonForm for DissectionAnnotation {
    fn json_schema() -> String {
        wj::object_schema(
            esd_core::annotation::SCHEMA_NAME,
            json!({
                "image_timestamp_ns": {"type": "integer", "minimum": 0, "description": "log time of the annotated image message"},
                "image_width": {"type": "integer", "minimum": 1},
                "image_height": {"type": "integer", "minimum": 1},
                "trajectories": points_list(2),
                "safety_margins": points_list(3),
                "clip": {"type": "string"}
            }),
            &[
                "image_timestamp_ns",
                "image_width",
                "image_height",
                "trajectories",
                "safety_margins",
            ],
        )
    }
}
