//! What each channel's messages are: MCAP schemas and encodings.

use prost::Message as _;

/// JSON Schemas of rotortwin's JSON formats, as recorded in MCAP schemas.
pub const ACCEL_V1_SCHEMA: &str = include_str!("../../../../../configs/schemas/accel-block-v1.schema.json");
pub const SPEED_V1_SCHEMA: &str = include_str!("../../../../../configs/schemas/speed-v1.schema.json");

/// How a topic's messages are encoded, for its MCAP channel and schema.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ChannelKind {
    AccelJsonV1,
    SpeedJsonV1,
    SparkplugB,
    /// A topic nobody configured: recorded without a schema.
    Unknown,
}

impl ChannelKind {
    /// (schema name, schema encoding, schema data, message encoding).
    pub(super) fn schema(self) -> Option<(&'static str, &'static str, Vec<u8>, &'static str)> {
        match self {
            ChannelKind::AccelJsonV1 => Some((
                "rotortwin.AccelBlockV1",
                "jsonschema",
                ACCEL_V1_SCHEMA.as_bytes().to_vec(),
                "json",
            )),
            ChannelKind::SpeedJsonV1 => Some((
                "rotortwin.SpeedV1",
                "jsonschema",
                SPEED_V1_SCHEMA.as_bytes().to_vec(),
                "json",
            )),
            ChannelKind::SparkplugB => Some((
                "org.eclipse.tahu.protobuf.Payload",
                "protobuf",
                sparkplug_descriptor_set(),
                "protobuf",
            )),
            ChannelKind::Unknown => None,
        }
    }
}

/// A binary `FileDescriptorSet` of the Sparkplug B subset rotortwin reads
/// (`src/ingest/sparkplug.rs`), built in code so no protoc is needed. MCAP's
/// protobuf schema encoding requires one.
pub fn sparkplug_descriptor_set() -> Vec<u8> {
    use prost_types::field_descriptor_proto::{Label, Type};
    use prost_types::{
        DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet, OneofDescriptorProto,
    };
    let field =
        |name: &str, number: i32, ty: Type, type_name: Option<&str>, label: Label, oneof: Option<i32>| {
            FieldDescriptorProto {
                name: Some(name.into()),
                number: Some(number),
                label: Some(label as i32),
                r#type: Some(ty as i32),
                type_name: type_name.map(Into::into),
                oneof_index: oneof,
                ..Default::default()
            }
        };
    use Label::{Optional as O, Repeated as R};
    let metric = DescriptorProto {
        name: Some("Metric".into()),
        field: vec![
            field("name", 1, Type::String, None, O, None),
            field("alias", 2, Type::Uint64, None, O, None),
            field("timestamp", 3, Type::Uint64, None, O, None),
            field("datatype", 4, Type::Uint32, None, O, None),
            field("is_historical", 5, Type::Bool, None, O, None),
            field("is_transient", 6, Type::Bool, None, O, None),
            field("is_null", 7, Type::Bool, None, O, None),
            field("int_value", 10, Type::Uint32, None, O, Some(0)),
            field("long_value", 11, Type::Uint64, None, O, Some(0)),
            field("float_value", 12, Type::Float, None, O, Some(0)),
            field("double_value", 13, Type::Double, None, O, Some(0)),
            field("boolean_value", 14, Type::Bool, None, O, Some(0)),
            field("string_value", 15, Type::String, None, O, Some(0)),
            field("bytes_value", 16, Type::Bytes, None, O, Some(0)),
        ],
        oneof_decl: vec![OneofDescriptorProto {
            name: Some("value".into()),
            ..Default::default()
        }],
        ..Default::default()
    };
    let payload = DescriptorProto {
        name: Some("Payload".into()),
        field: vec![
            field("timestamp", 1, Type::Uint64, None, O, None),
            field(
                "metrics",
                2,
                Type::Message,
                Some(".org.eclipse.tahu.protobuf.Payload.Metric"),
                R,
                None,
            ),
            field("seq", 3, Type::Uint64, None, O, None),
            field("uuid", 4, Type::String, None, O, None),
            field("body", 5, Type::Bytes, None, O, None),
        ],
        nested_type: vec![metric],
        ..Default::default()
    };
    FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some("sparkplug_b.proto".into()),
            package: Some("org.eclipse.tahu.protobuf".into()),
            message_type: vec![payload],
            syntax: Some("proto2".into()),
            ..Default::default()
        }],
    }
    .encode_to_vec()
}
