//! JSON schemas of the Foxglove SDK's `foxglove.*` messages, derived from the
//! SDK's own protobuf descriptors, so that a JSON channel (`labels.mcap`'s
//! `/labels`, which outside tools decode without protobuf) carries the same
//! definition as the SDK's protobuf one: the same messages, field names and
//! enum values, in the JSON conventions of Foxglove's published schemas
//! (times and durations as `{sec, nsec}`, enums as their numbers, bytes as
//! base64).

use std::collections::HashMap;

use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, EnumDescriptorProto, FileDescriptorSet};
use serde_json::{json, Map, Value};

/// Why a schema could not be derived.
#[derive(Debug, thiserror::Error)]
pub enum SchemaError {
    #[error("the Foxglove SDK gives no schema for this type")]
    NoSchema,
    #[error("schema {name}: encoded as `{encoding}`, not protobuf")]
    NotProtobuf { name: String, encoding: String },
    #[error("schema {name}: its descriptor does not decode: {source}")]
    Descriptor {
        name: String,
        source: prost::DecodeError,
    },
    #[error("schema {name}: no message or enum `{missing}` in its descriptor")]
    Missing { name: String, missing: String },
}

/// The messages and enums of a descriptor set, by full name (`.pkg.Msg`).
struct Index<'a> {
    messages: HashMap<String, &'a DescriptorProto>,
    enums: HashMap<String, &'a EnumDescriptorProto>,
}

impl<'a> Index<'a> {
    fn new(set: &'a FileDescriptorSet) -> Self {
        let mut index = Index {
            messages: HashMap::new(),
            enums: HashMap::new(),
        };
        for file in &set.file {
            let prefix = match file.package() {
                "" => String::new(),
                p => format!(".{p}"),
            };
            for m in &file.message_type {
                index.add_message(&prefix, m);
            }
            for e in &file.enum_type {
                index.enums.insert(format!("{prefix}.{}", e.name()), e);
            }
        }
        index
    }

    fn add_message(&mut self, prefix: &str, m: &'a DescriptorProto) {
        let name = format!("{prefix}.{}", m.name());
        for nested in &m.nested_type {
            self.add_message(&name, nested);
        }
        for e in &m.enum_type {
            self.enums.insert(format!("{name}.{}", e.name()), e);
        }
        self.messages.insert(name, m);
    }
}

/// `{sec, nsec}`: how Foxglove's JSON schemas write a time (`sec` ≥ 0) or a
/// duration (`sec` signed).
fn time_schema(title: &str, signed: bool) -> Value {
    let mut sec = json!({"type": "integer"});
    if !signed {
        sec["minimum"] = json!(0);
    }
    json!({
        "type": "object",
        "title": title,
        "properties": {
            "sec": sec,
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        }
    })
}

fn message_schema(index: &Index, schema: &str, full_name: &str) -> Result<Value, SchemaError> {
    let missing = || SchemaError::Missing {
        name: schema.to_string(),
        missing: full_name.to_string(),
    };
    let m = index.messages.get(full_name).ok_or_else(missing)?;
    let mut properties = Map::new();
    for f in &m.field {
        let base = match f.r#type() {
            Type::Double | Type::Float => json!({"type": "number"}),
            Type::Int32
            | Type::Int64
            | Type::Uint32
            | Type::Uint64
            | Type::Sint32
            | Type::Sint64
            | Type::Fixed32
            | Type::Fixed64
            | Type::Sfixed32
            | Type::Sfixed64 => json!({"type": "integer"}),
            Type::Bool => json!({"type": "boolean"}),
            Type::String => json!({"type": "string"}),
            Type::Bytes => json!({"type": "string", "contentEncoding": "base64"}),
            Type::Enum => {
                let e = index
                    .enums
                    .get(f.type_name())
                    .ok_or_else(|| SchemaError::Missing {
                        name: schema.to_string(),
                        missing: f.type_name().to_string(),
                    })?;
                let values: Vec<Value> = e
                    .value
                    .iter()
                    .map(|v| json!({"title": v.name(), "const": v.number()}))
                    .collect();
                json!({"title": f.type_name().trim_start_matches('.'), "oneOf": values})
            }
            Type::Message | Type::Group => match f.type_name() {
                ".google.protobuf.Timestamp" => time_schema("time", false),
                ".google.protobuf.Duration" => time_schema("duration", true),
                nested => message_schema(index, schema, nested)?,
            },
        };
        let field = if f.label() == Label::Repeated {
            json!({"type": "array", "items": base})
        } else {
            base
        };
        properties.insert(f.name().to_string(), field);
    }
    Ok(json!({
        "title": full_name.trim_start_matches('.'),
        "type": "object",
        "properties": properties
    }))
}

/// The JSON schema (`jsonschema` encoding) of the SDK message `T`, e.g.
/// `json_schema::<foxglove::schemas::SceneUpdate>()`.
pub fn json_schema<T: foxglove::Encode>() -> Result<Value, SchemaError> {
    let s = T::get_schema().ok_or(SchemaError::NoSchema)?;
    if s.encoding != "protobuf" {
        return Err(SchemaError::NotProtobuf {
            name: s.name,
            encoding: s.encoding,
        });
    }
    let set = FileDescriptorSet::decode(&*s.data).map_err(|source| SchemaError::Descriptor {
        name: s.name.clone(),
        source,
    })?;
    let mut schema = message_schema(&Index::new(&set), &s.name, &format!(".{}", s.name))?;
    schema["$comment"] = json!(format!(
        "Derived by lintel from the protobuf descriptor of {} in the Foxglove SDK",
        s.name
    ));
    Ok(schema)
}

/// Where `value` does not fit `schema` (a key the schema does not have, a
/// value of another type, an enum number it does not list); empty when it
/// fits. Only the parts of JSON Schema that [`json_schema`] writes are read.
pub fn misfits(value: &Value, schema: &Value) -> Vec<String> {
    let mut out = Vec::new();
    misfits_at("$", value, schema, &mut out);
    out
}

fn misfits_at(at: &str, value: &Value, schema: &Value, out: &mut Vec<String>) {
    if let Some(options) = schema.get("oneOf").and_then(Value::as_array) {
        if !options.iter().any(|o| o.get("const") == Some(value)) {
            out.push(format!("{at}: {value} is none of the enum's values"));
        }
        return;
    }
    let fits = match schema.get("type").and_then(Value::as_str) {
        Some("object") => value.is_object(),
        Some("array") => value.is_array(),
        Some("number") => value.is_number(),
        Some("integer") => value.is_i64() || value.is_u64(),
        Some("boolean") => value.is_boolean(),
        Some("string") => value.is_string(),
        _ => true,
    };
    if !fits {
        out.push(format!("{at}: {value} is not of type {}", schema["type"]));
        return;
    }
    match value {
        Value::Object(fields) => {
            let props = schema.get("properties").and_then(Value::as_object);
            for (k, v) in fields {
                match props.and_then(|p| p.get(k)) {
                    Some(s) => misfits_at(&format!("{at}.{k}"), v, s, out),
                    None => out.push(format!("{at}: no field `{k}` in the schema")),
                }
            }
        }
        Value::Array(items) => {
            if let Some(s) = schema.get("items") {
                for (i, v) in items.iter().enumerate() {
                    misfits_at(&format!("{at}[{i}]"), v, s, out);
                }
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scene_update_schema_has_foxglove_s_fields() {
        let s = json_schema::<foxglove::schemas::SceneUpdate>().unwrap();
        assert_eq!(s["title"], "foxglove.SceneUpdate");
        let entity = &s["properties"]["entities"]["items"];
        assert_eq!(entity["title"], "foxglove.SceneEntity");
        let mut fields: Vec<&str> = entity["properties"]
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        fields.sort();
        assert_eq!(
            fields,
            [
                "arrows",
                "cubes",
                "cylinders",
                "frame_id",
                "frame_locked",
                "id",
                "lifetime",
                "lines",
                "metadata",
                "models",
                "spheres",
                "texts",
                "timestamp",
                "triangles"
            ]
        );
        let line = &entity["properties"]["lines"]["items"];
        let kinds: Vec<(&str, i64)> = line["properties"]["type"]["oneOf"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| (v["title"].as_str().unwrap(), v["const"].as_i64().unwrap()))
            .collect();
        assert_eq!(
            kinds,
            [("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)]
        );
        assert_eq!(entity["properties"]["timestamp"]["title"], "time");
        assert_eq!(entity["properties"]["lifetime"]["title"], "duration");
        let deletion = &s["properties"]["deletions"]["items"]["properties"];
        assert!(deletion["type"]["oneOf"].is_array());
        let model = &entity["properties"]["models"]["items"]["properties"];
        assert_eq!(model["data"]["contentEncoding"], "base64");
    }

    #[test]
    fn misfits_names_unknown_fields_wrong_types_and_enum_values() {
        let s = json_schema::<foxglove::schemas::SceneUpdate>().unwrap();
        assert!(misfits(&json!({"entities": [], "deletions": []}), &s).is_empty());
        let bad = json!({
            "entities": [{"id": 3, "colour": 1, "lines": [{"type": 7}]}],
        });
        let m = misfits(&bad, &s);
        assert_eq!(m.len(), 3, "{m:?}");
        assert!(m.iter().any(|e| e.contains("`colour`")));
        assert!(m.iter().any(|e| e.contains("$.entities[0].id")));
        assert!(m.iter().any(|e| e.contains("lines[0].type")));
    }
}
