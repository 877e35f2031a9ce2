//! Naming what differs when a run would resume over files of other settings: the first
//! field (as a dotted path) whose value differs between two JSON records, so the refusal
//! can say "seed = 0, this run has 5" rather than "another configuration".

use serde_json::Value;

/// The first leaf (depth first, keys in order) where `recorded` and `requested` differ, as
/// (dotted path, recorded value, requested value). Objects are compared key by key (a key
/// one side lacks compares as `null`); anything else as a whole.
pub(crate) fn first_difference(
    recorded: &Value,
    requested: &Value,
) -> Option<(String, Value, Value)> {
    fn walk(path: &str, a: &Value, b: &Value) -> Option<(String, Value, Value)> {
        match (a, b) {
            (Value::Object(x), Value::Object(y)) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                keys.into_iter().find_map(|k| {
                    let child = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    walk(
                        &child,
                        x.get(k).unwrap_or(&Value::Null),
                        y.get(k).unwrap_or(&Value::Null),
                    )
                })
            }
            _ if a == b => None,
            _ => Some((path.to_string(), a.clone(), b.clone())),
        }
    }
    walk("", recorded, requested)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn names_the_first_differing_leaf() {
        let a = json!({"seed": 0, "hand": {"width": 0.085, "depth": 0.06}, "n": [1, 2]});
        assert_eq!(first_difference(&a, &a), None);
        let b = json!({"seed": 0, "hand": {"width": 0.085, "depth": 0.07}, "n": [1, 2]});
        assert_eq!(
            first_difference(&a, &b),
            Some(("hand.depth".into(), json!(0.06), json!(0.07)))
        );
        let c = json!({"seed": 5, "hand": {"width": 0.085, "depth": 0.06}, "n": [1, 3], "x": 1});
        assert_eq!(
            first_difference(&a, &c),
            Some(("n".into(), json!([1, 2]), json!([1, 3])))
        );
        let d = json!({"seed": 0, "hand": {"width": 0.085, "depth": 0.06}, "n": [1, 2], "x": 1});
        assert_eq!(
            first_difference(&a, &d),
            Some(("x".into(), Value::Null, json!(1)))
        );
    }
}
