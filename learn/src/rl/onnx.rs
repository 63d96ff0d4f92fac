//! ONNX export of the actor alone: observation normalisation (as `Sub`/`Div` nodes with
//! constant initialisers), the MLP as `Gemm` + activation nodes, output = the deterministic
//! action mean. No MPC, no critic, no std.
//!
//! The protobuf messages are declared here with `prost` derives, field numbers from ONNX's
//! `onnx.proto` (only the fields we write). The model uses IR version 8 and the default-domain
//! opset 17; input `obs` `[batch, actor_obs_dim]` f32, output `actions` `[batch, action_dim]`
//! f32, with a symbolic `batch` dimension.

use std::path::Path;

use prost::Message;

use crate::rl::error::{RlError, RlResult};
use crate::rl::nn::{Activation, Mlp, Network};
use crate::rl::normalizer::EmpiricalNormalizer;
use crate::rl::ppo::ActorCritic;

/// ONNX IR version written.
pub const IR_VERSION: i64 = 8;
/// Default-domain opset written.
pub const OPSET_VERSION: i64 = 17;
/// Graph input name.
pub const INPUT_NAME: &str = "obs";
/// Graph output name.
pub const OUTPUT_NAME: &str = "actions";

/// `onnx.ModelProto` (subset).
#[derive(Clone, PartialEq, Message)]
pub struct ModelProto {
    /// IR version.
    #[prost(int64, tag = "1")]
    pub ir_version: i64,
    /// Producer.
    #[prost(string, tag = "2")]
    pub producer_name: String,
    /// Producer version.
    #[prost(string, tag = "3")]
    pub producer_version: String,
    /// Model version.
    #[prost(int64, tag = "5")]
    pub model_version: i64,
    /// Free text.
    #[prost(string, tag = "6")]
    pub doc_string: String,
    /// The graph.
    #[prost(message, optional, tag = "7")]
    pub graph: Option<GraphProto>,
    /// Opsets used.
    #[prost(message, repeated, tag = "8")]
    pub opset_import: Vec<OperatorSetIdProto>,
}

/// `onnx.OperatorSetIdProto`.
#[derive(Clone, PartialEq, Message)]
pub struct OperatorSetIdProto {
    /// Domain ("" = default ONNX domain).
    #[prost(string, tag = "1")]
    pub domain: String,
    /// Opset version.
    #[prost(int64, tag = "2")]
    pub version: i64,
}

/// `onnx.GraphProto` (subset).
#[derive(Clone, PartialEq, Message)]
pub struct GraphProto {
    /// Nodes in topological order.
    #[prost(message, repeated, tag = "1")]
    pub node: Vec<NodeProto>,
    /// Graph name.
    #[prost(string, tag = "2")]
    pub name: String,
    /// Constant tensors.
    #[prost(message, repeated, tag = "5")]
    pub initializer: Vec<TensorProto>,
    /// Free text.
    #[prost(string, tag = "10")]
    pub doc_string: String,
    /// Graph inputs.
    #[prost(message, repeated, tag = "11")]
    pub input: Vec<ValueInfoProto>,
    /// Graph outputs.
    #[prost(message, repeated, tag = "12")]
    pub output: Vec<ValueInfoProto>,
}

/// `onnx.NodeProto` (subset).
#[derive(Clone, PartialEq, Message)]
pub struct NodeProto {
    /// Input value names.
    #[prost(string, repeated, tag = "1")]
    pub input: Vec<String>,
    /// Output value names.
    #[prost(string, repeated, tag = "2")]
    pub output: Vec<String>,
    /// Node name.
    #[prost(string, tag = "3")]
    pub name: String,
    /// Operator.
    #[prost(string, tag = "4")]
    pub op_type: String,
    /// Attributes.
    #[prost(message, repeated, tag = "5")]
    pub attribute: Vec<AttributeProto>,
}

/// `onnx.AttributeProto` (float and int attributes only).
#[derive(Clone, PartialEq, Message)]
pub struct AttributeProto {
    /// Attribute name.
    #[prost(string, tag = "1")]
    pub name: String,
    /// Float value.
    #[prost(float, tag = "2")]
    pub f: f32,
    /// Int value.
    #[prost(int64, tag = "3")]
    pub i: i64,
    /// `AttributeType`: 1 = FLOAT, 2 = INT.
    #[prost(int32, tag = "20")]
    pub r#type: i32,
}

/// `onnx.TensorProto` (dense f32 via `raw_data`).
#[derive(Clone, PartialEq, Message)]
pub struct TensorProto {
    /// Shape.
    #[prost(int64, repeated, tag = "1")]
    pub dims: Vec<i64>,
    /// `DataType`: 1 = FLOAT.
    #[prost(int32, tag = "2")]
    pub data_type: i32,
    /// Name (initialisers are referenced by it).
    #[prost(string, tag = "8")]
    pub name: String,
    /// Little-endian element bytes.
    #[prost(bytes = "vec", tag = "9")]
    pub raw_data: Vec<u8>,
}

/// `onnx.ValueInfoProto`.
#[derive(Clone, PartialEq, Message)]
pub struct ValueInfoProto {
    /// Value name.
    #[prost(string, tag = "1")]
    pub name: String,
    /// Type.
    #[prost(message, optional, tag = "2")]
    pub r#type: Option<TypeProto>,
}

/// `onnx.TypeProto` with only the `tensor_type` case of its oneof.
#[derive(Clone, PartialEq, Message)]
pub struct TypeProto {
    /// Tensor type.
    #[prost(message, optional, tag = "1")]
    pub tensor_type: Option<TypeProtoTensor>,
}

/// `onnx.TypeProto.Tensor`.
#[derive(Clone, PartialEq, Message)]
pub struct TypeProtoTensor {
    /// Element `DataType`.
    #[prost(int32, tag = "1")]
    pub elem_type: i32,
    /// Shape.
    #[prost(message, optional, tag = "2")]
    pub shape: Option<TensorShapeProto>,
}

/// `onnx.TensorShapeProto`.
#[derive(Clone, PartialEq, Message)]
pub struct TensorShapeProto {
    /// Dimensions.
    #[prost(message, repeated, tag = "1")]
    pub dim: Vec<Dimension>,
}

/// `onnx.TensorShapeProto.Dimension`: exactly one of `dim_value` / `dim_param` is set.
#[derive(Clone, PartialEq, Message)]
pub struct Dimension {
    /// Fixed size.
    #[prost(int64, optional, tag = "1")]
    pub dim_value: Option<i64>,
    /// Symbolic size.
    #[prost(string, optional, tag = "2")]
    pub dim_param: Option<String>,
}

const FLOAT: i32 = 1;

fn tensor(name: &str, dims: &[usize], data: &[f32]) -> TensorProto {
    TensorProto {
        dims: dims.iter().map(|&d| d as i64).collect(),
        data_type: FLOAT,
        name: name.to_string(),
        raw_data: data.iter().flat_map(|v| v.to_le_bytes()).collect(),
    }
}

fn value_info(name: &str, width: usize) -> ValueInfoProto {
    ValueInfoProto {
        name: name.to_string(),
        r#type: Some(TypeProto {
            tensor_type: Some(TypeProtoTensor {
                elem_type: FLOAT,
                shape: Some(TensorShapeProto {
                    dim: vec![
                        Dimension {
                            dim_value: None,
                            dim_param: Some("batch".to_string()),
                        },
                        Dimension {
                            dim_value: Some(width as i64),
                            dim_param: None,
                        },
                    ],
                }),
            }),
        }),
    }
}

fn node(
    op: &str,
    name: &str,
    inputs: &[&str],
    output: &str,
    attribute: Vec<AttributeProto>,
) -> NodeProto {
    NodeProto {
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: vec![output.to_string()],
        name: name.to_string(),
        op_type: op.to_string(),
        attribute,
    }
}

/// Builds the ONNX model of `actor` with an optional input normaliser.
pub fn actor_model(actor: &Mlp, normalizer: Option<&EmpiricalNormalizer>) -> RlResult<ModelProto> {
    let mut nodes = Vec::new();
    let mut inits = Vec::new();
    let mut cur = INPUT_NAME.to_string();
    if let Some(n) = normalizer {
        if n.dim() != actor.input_dim() {
            return Err(RlError::EnvMismatch(format!(
                "actor normaliser has dim {}, actor input {}",
                n.dim(),
                actor.input_dim()
            )));
        }
        inits.push(tensor("obs_mean", &[n.dim()], &n.mean));
        inits.push(tensor("obs_std_plus_eps", &[n.dim()], &n.denominators()));
        nodes.push(node(
            "Sub",
            "normalize_sub",
            &[&cur, "obs_mean"],
            "obs_centered",
            vec![],
        ));
        nodes.push(node(
            "Div",
            "normalize_div",
            &["obs_centered", "obs_std_plus_eps"],
            "obs_normalized",
            vec![],
        ));
        cur = "obs_normalized".to_string();
    }
    let n_layers = actor.layers().len();
    for l in 0..n_layers {
        let (Some(lay), Some((w, b))) = (actor.layers().get(l), actor.layer_params(l)) else {
            break;
        };
        let wn = format!("layer{l}.weight");
        let bn = format!("layer{l}.bias");
        inits.push(tensor(&wn, &[lay.in_dim, lay.out_dim], w));
        inits.push(tensor(&bn, &[lay.out_dim], b));
        let last = l + 1 == n_layers;
        let gemm_out = if last {
            OUTPUT_NAME.to_string()
        } else {
            format!("layer{l}.linear")
        };
        nodes.push(node(
            "Gemm",
            &format!("layer{l}.gemm"),
            &[&cur, &wn, &bn],
            &gemm_out,
            vec![],
        ));
        cur = gemm_out;
        if !last {
            let act_out = format!("layer{l}.act");
            let act = actor.shape().activation;
            let (op, attrs) = match act {
                Activation::Elu => (
                    "Elu",
                    vec![AttributeProto {
                        name: "alpha".to_string(),
                        f: 1.0,
                        i: 0,
                        r#type: 1,
                    }],
                ),
                Activation::Relu => ("Relu", vec![]),
                Activation::Tanh => ("Tanh", vec![]),
                Activation::Identity => ("Identity", vec![]),
            };
            nodes.push(node(
                op,
                &format!("layer{l}.{}", op.to_lowercase()),
                &[&cur],
                &act_out,
                attrs,
            ));
            cur = act_out;
        }
    }
    if n_layers == 0 {
        return Err(RlError::EnvMismatch("actor has no layers".to_string()));
    }
    Ok(ModelProto {
        ir_version: IR_VERSION,
        producer_name: "mpcrl".to_string(),
        producer_version: env!("CARGO_PKG_VERSION").to_string(),
        model_version: 1,
        doc_string: "mpcrl actor: deterministic action mean from actor observations".to_string(),
        graph: Some(GraphProto {
            node: nodes,
            name: "actor".to_string(),
            initializer: inits,
            doc_string: String::new(),
            input: vec![value_info(INPUT_NAME, actor.input_dim())],
            output: vec![value_info(OUTPUT_NAME, actor.output_dim())],
        }),
        opset_import: vec![OperatorSetIdProto {
            domain: String::new(),
            version: OPSET_VERSION,
        }],
    })
}

/// Serialised ONNX bytes of the policy's actor (with its normaliser when enabled).
pub fn actor_onnx_bytes(policy: &ActorCritic) -> RlResult<Vec<u8>> {
    Ok(actor_model(&policy.actor, policy.actor_normalizer.as_ref())?.encode_to_vec())
}

/// Writes the policy's actor as an ONNX file.
pub fn export_actor_onnx(policy: &ActorCritic, path: &Path) -> RlResult<()> {
    let bytes = actor_onnx_bytes(policy)?;
    std::fs::write(path, bytes).map_err(|source| RlError::Io {
        path: path.to_path_buf(),
        source,
    })
}

impl crate::rl::runner::OnPolicyRunner {
    /// Writes the runner's actor (with its observation normaliser) as an ONNX file.
    pub fn export_onnx(&self, path: &Path) -> RlResult<()> {
        export_actor_onnx(self.policy(), path)
    }
}
