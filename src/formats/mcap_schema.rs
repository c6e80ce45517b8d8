//! The MCAP schema Sift writes and reads: topic names, the channel metadata key of the
//! provenance, and the `sift.Transition` protobuf message with its descriptor. The reader
//! (`formats::mcap`) and the writer (`export::mcap`) both take them from here.

/// Topic of the full transitions.
pub const TRANSITIONS_TOPIC: &str = "/sift/transitions";
/// Topic of the frame transforms.
pub const TF_TOPIC: &str = "/tf";
/// Topic of the scene primitives.
pub const SCENE_TOPIC: &str = "/scene";
/// Schema name of the transition message.
pub const TRANSITION_SCHEMA: &str = "sift.Transition";
/// Channel metadata key of the provenance JSON.
pub const PROVENANCE_KEY: &str = "sift_provenance";

/// One transition as stored on `/sift/transitions` (proto3):
/// ```text
/// message Transition {
///   uint32 episode = 1;             // episode index in the file
///   uint32 step = 2;                // step within the episode, from 0
///   repeated float observation = 3; // obs_dim values, the layout's field order
///   repeated float action = 4;      // 9 joint torques (N m)
///   float reward = 5;
///   bool timeout = 6;               // true at the episode's last step
/// }
/// ```
#[derive(Clone, PartialEq, prost::Message)]
pub struct Transition {
    /// Episode index.
    #[prost(uint32, tag = "1")]
    pub episode: u32,
    /// Step within the episode.
    #[prost(uint32, tag = "2")]
    pub step: u32,
    /// Observation row.
    #[prost(float, repeated, tag = "3")]
    pub observation: Vec<f32>,
    /// Action row.
    #[prost(float, repeated, tag = "4")]
    pub action: Vec<f32>,
    /// Reward.
    #[prost(float, tag = "5")]
    pub reward: f32,
    /// Timeout (last step).
    #[prost(bool, tag = "6")]
    pub timeout: bool,
}

/// The protobuf `FileDescriptorSet` of [`Transition`] (the MCAP schema data).
pub fn transition_descriptor() -> Vec<u8> {
    use prost_types::field_descriptor_proto::{Label, Type};
    use prost_types::{
        DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet,
    };
    let field = |name: &str, number: i32, t: Type, repeated: bool| FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number),
        label: Some(if repeated {
            Label::Repeated
        } else {
            Label::Optional
        } as i32),
        r#type: Some(t as i32),
        json_name: Some(name.into()),
        ..FieldDescriptorProto::default()
    };
    let set = FileDescriptorSet {
        file: vec![FileDescriptorProto {
            name: Some("sift/transition.proto".into()),
            package: Some("sift".into()),
            syntax: Some("proto3".into()),
            message_type: vec![DescriptorProto {
                name: Some("Transition".into()),
                field: vec![
                    field("episode", 1, Type::Uint32, false),
                    field("step", 2, Type::Uint32, false),
                    field("observation", 3, Type::Float, true),
                    field("action", 4, Type::Float, true),
                    field("reward", 5, Type::Float, false),
                    field("timeout", 6, Type::Bool, false),
                ],
                ..DescriptorProto::default()
            }],
            ..FileDescriptorProto::default()
        }],
    };
    prost::Message::encode_to_vec(&set)
}
