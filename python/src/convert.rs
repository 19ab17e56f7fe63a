//! Conversions at the binding's edge: Python values into the TOML values and argument
//! strings the engine parses (with its own serde types, so its messages name the keys),
//! and engine errors and results back into Python.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
use serde::de::{DeserializeOwned, IntoDeserializer};

/// An engine error as the `ValueError` that carries its message.
pub fn value_error(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// A serde value as the Python object `json.loads` makes of it (floats round-trip).
pub fn to_py(py: Python<'_>, v: &impl serde::Serialize) -> PyResult<PyObject> {
    let text = serde_json::to_string(v).map_err(value_error)?;
    Ok(py.import("json")?.call_method1("loads", (text,))?.unbind())
}

/// A string argument as the engine's type of the config key it stands for (`backend=` as
/// a [`gpomcp::rollout::BackendKind`], `interpolation=` as an
/// [`gpomcp::config::InterpolationKind`]), by that type's own serde names: an error
/// names the argument and the values it takes.
pub fn parse_arg<T: DeserializeOwned>(name: &str, value: &str) -> PyResult<T> {
    T::deserialize(value.into_deserializer())
        .map_err(|e: serde::de::value::Error| value_error(format!("{name}: {e}")))
}

/// A dict as the table of a config file (`what` names it in errors): the engine's
/// type of that table deserialises it, so an unknown or missing key is named as the
/// engine names it.
pub fn table<T: DeserializeOwned>(what: &str, d: &Bound<'_, PyDict>) -> PyResult<T> {
    T::deserialize(toml_value(d.as_any(), what)?).map_err(|e| value_error(format!("{what}: {e}")))
}

/// A Python value as the TOML value a config file would hold: a dict as a table, a list
/// or tuple as an array, a bool, int, float or str as itself, and a NumPy scalar or array
/// as its `tolist()`. NaN and infinities stay floats (the engine's checks refuse them
/// with the key's name). `key`, dotted as in a sweep's grid, names the value in errors.
pub fn toml_value(v: &Bound<'_, PyAny>, key: &str) -> PyResult<toml::Value> {
    use toml::Value;
    if let Ok(d) = v.downcast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, item) in d.iter() {
            let name: String = k.extract()?;
            let path = match key {
                "" => name.clone(),
                _ => format!("{key}.{name}"),
            };
            t.insert(name, toml_value(&item, &path)?);
        }
        return Ok(Value::Table(t));
    }
    // Before int: a Python bool is an int.
    if let Ok(b) = v.downcast::<PyBool>() {
        return Ok(Value::Boolean(b.is_true()));
    }
    if v.downcast::<PyInt>().is_ok() {
        return v
            .extract()
            .map(Value::Integer)
            .map_err(|e| value_error(format!("key `{key}`: {e}")));
    }
    if let Ok(f) = v.downcast::<PyFloat>() {
        return Ok(Value::Float(f.value()));
    }
    if let Ok(s) = v.downcast::<PyString>() {
        return Ok(Value::String(s.to_cow()?.into_owned()));
    }
    if v.downcast::<PyList>().is_ok() || v.downcast::<PyTuple>().is_ok() {
        return v
            .try_iter()?
            .map(|item| toml_value(&item?, key))
            .collect::<PyResult<Vec<_>>>()
            .map(Value::Array);
    }
    if v.hasattr("tolist")? {
        return toml_value(&v.call_method0("tolist")?, key);
    }
    Err(value_error(format!(
        "key `{key}`: a {} has no TOML value (expected a dict, list, tuple, bool, int, float or str)",
        v.get_type().name()?
    )))
}
