//! The scene file as a JSON Schema (`medrob schema`), derived from the schema types with
//! schemars, so an editor (VS Code's Even Better TOML, taplo, any JSON Schema tool) can
//! check and complete a scene as it is written. Two things are added to what the derive
//! gives: a `[[task]]` entry is one of the executors' tables merged with the task stack's
//! keys (the loader reads them apart; `schema::task_schema`), and every table rejects keys it
//! does not know, as the loader does.

use serde_json::{Value, json};

use super::schema::SceneFile;

/// The JSON Schema (draft 2020-12) of a scene file.
pub fn scene_schema() -> Value {
    let mut schema = schemars::schema_for!(SceneFile).to_value();
    if let Some(o) = schema.as_object_mut() {
        o.insert(
            "$id".into(),
            json!(format!(
                "https://medrob.dev/schema/{}/scene.schema.json",
                crate::VERSION
            )),
        );
        o.insert("title".into(), json!("medrob scene file"));
        o.insert(
            "description".into(),
            json!(format!(
                "A medrob {} scene (TOML): the room, its tasks and its expectations. Ranges and cross-references are checked by `medrob validate`.",
                crate::VERSION
            )),
        );
    }
    close_tables(&mut schema);
    schema
}

/// Every object schema with properties and no rule for other keys rejects them (the
/// loader reports unknown keys as errors).
fn close_tables(v: &mut Value) {
    match v {
        Value::Object(o) => {
            if o.contains_key("properties") && !o.contains_key("additionalProperties") {
                o.insert("additionalProperties".into(), Value::Bool(false));
            }
            for x in o.values_mut() {
                close_tables(x);
            }
        }
        Value::Array(a) => a.iter_mut().for_each(close_tables),
        _ => {}
    }
}
