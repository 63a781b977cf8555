//! Python values into scenario tables: dicts, lists, numbers, strings and booleans as they
//! are, and any object with a `to_scenario()` method (the builders of `dcm/build.py`) as what
//! that returns. `field` names where a value sits, for errors.

use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

use crate::errors::invalid;

/// `value` as a TOML value.
pub fn to_toml(value: &Bound<'_, PyAny>, field: &str) -> PyResult<toml::Value> {
    let py = value.py();
    if value.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(value.extract()?));
    }
    if value.is_instance_of::<PyInt>() {
        let v: i64 = value.extract().map_err(|_| invalid(py, format!("{field}: an integer out of range")))?;
        return Ok(toml::Value::Integer(v));
    }
    if value.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(value.extract()?));
    }
    if value.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(value.extract()?));
    }
    if let Ok(dict) = value.cast::<PyDict>() {
        let mut table = toml::Table::new();
        for (k, v) in dict.iter() {
            let key: String =
                k.extract().map_err(|_| invalid(py, format!("{field}: keys must be strings, got {k}")))?;
            if v.is_none() {
                continue;
            }
            let at = if field.is_empty() { key.clone() } else { format!("{field}.{key}") };
            table.insert(key, to_toml(&v, &at)?);
        }
        return Ok(toml::Value::Table(table));
    }
    if value.is_instance_of::<PyList>() || value.is_instance_of::<PyTuple>() {
        let items = value
            .try_iter()?
            .enumerate()
            .map(|(i, v)| to_toml(&v?, &format!("{field}[{i}]")))
            .collect::<PyResult<Vec<_>>>()?;
        return Ok(toml::Value::Array(items));
    }
    if value.hasattr("to_scenario")? {
        return to_toml(&value.call_method0("to_scenario")?, field);
    }
    // numpy arrays: as the lists of numbers they hold.
    if value.hasattr("tolist")? && value.hasattr("shape")? {
        return to_toml(&value.call_method0("tolist")?, field);
    }
    // numpy scalars and other numbers.
    if let Ok(v) = value.extract::<f64>() {
        return Ok(toml::Value::Float(v));
    }
    Err(invalid(
        py,
        format!(
            "{field}: a {} cannot go into a scenario (use numbers, strings, lists, dicts or dcm's builders)",
            value.get_type()
        ),
    ))
}
