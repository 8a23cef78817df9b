//! Named base parameters: a robot-side TOML file defining each base parameter as a linear
//! combination of the links' standard inertial parameters (spec §3).
//!
//! Format (`config/robots/<robot>.base_params.toml`):
//!
//! ```toml
//! robot = "paper4dof"          # optional: must equal the URDF robot name
//!
//! [[param]]
//! name = "pi1"
//! description = "m1 + m2 + m3 + m4"   # optional
//! [param.terms]                       # "<link>.<field>" = coefficient
//! "link1.m" = 1.0
//! "link2.m" = 1.0
//! ```
//!
//! Fields (Pinocchio order) are the standard parameters of that URDF link **in its own link
//! frame**, inertia about the **link frame origin** (not the COM): `m`, `mx`, `my`, `mz`
//! (first moment m·c), `ixx`, `ixy`, `iyy`, `ixz`, `iyz`, `izz`. Links merged into a body by a
//! fixed or locked joint keep their own frame here; the model maps them into the body.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use super::{Model, ModelError};

/// The ten standard-parameter field names, Pinocchio order.
pub const PARAM_FIELDS: [&str; 10] = [
    "m", "mx", "my", "mz", "ixx", "ixy", "iyy", "ixz", "iyz", "izz",
];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRepr {
    robot: Option<String>,
    #[serde(default)]
    param: Vec<ParamRepr>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamRepr {
    name: String,
    description: Option<String>,
    terms: BTreeMap<String, f64>,
}

/// One named base parameter: `Σ coefficient · (link, field)`.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedParamSpec {
    /// Parameter name (e.g. `pi1`).
    pub name: String,
    /// Free text.
    pub description: String,
    /// Terms `(link index in Model::links, field index in PARAM_FIELDS, coefficient)`.
    pub terms: Vec<(usize, usize, f64)>,
}

/// A parsed, model-checked named base-parameter file.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedBaseParamsSpec {
    /// The parameters in file order (this is the order of π and of the regressor's columns).
    pub params: Vec<NamedParamSpec>,
}

impl NamedBaseParamsSpec {
    /// Reads and checks a file against a model (link and field names, finite coefficients).
    pub fn load(path: impl AsRef<Path>, model: &Model) -> Result<Self, ModelError> {
        let path = path.as_ref();
        if !path.is_file() {
            return Err(ModelError::FileNotFound {
                path: path.to_path_buf(),
            });
        }
        let text = std::fs::read_to_string(path).map_err(|e| ModelError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::parse(&text, model).map_err(|e| match e {
            ModelError::Parse { message, .. } => ModelError::Parse {
                path: path.to_path_buf(),
                message,
            },
            other => other,
        })
    }

    /// Parses TOML text and checks it against a model.
    pub fn parse(text: &str, model: &Model) -> Result<Self, ModelError> {
        let file: FileRepr = toml::from_str(text).map_err(|e| ModelError::Parse {
            path: "<string>".into(),
            message: e.to_string(),
        })?;
        if let Some(robot) = &file.robot {
            if robot != &model.name {
                return Err(ModelError::NamedParamsBasis {
                    reason: format!("file is for robot '{robot}', the model is '{}'", model.name),
                });
            }
        }
        if file.param.is_empty() {
            return Err(ModelError::NamedParamsBasis {
                reason: "no [[param]] entries".into(),
            });
        }
        let mut params = Vec::with_capacity(file.param.len());
        for p in file.param {
            if params.iter().any(|q: &NamedParamSpec| q.name == p.name) {
                return Err(ModelError::NamedParam {
                    param: p.name,
                    reason: "defined twice".into(),
                });
            }
            let mut terms = Vec::with_capacity(p.terms.len());
            for (key, coef) in &p.terms {
                let err = |reason: String| ModelError::NamedParam {
                    param: p.name.clone(),
                    reason,
                };
                let (link, field) = key
                    .rsplit_once('.')
                    .ok_or_else(|| err(format!("term '{key}' is not '<link>.<field>'")))?;
                let li = model
                    .link_index(link)
                    .ok_or_else(|| err(format!("term '{key}': unknown link '{link}'")))?;
                let fi = PARAM_FIELDS
                    .iter()
                    .position(|f| *f == field)
                    .ok_or_else(|| {
                        err(format!(
                            "term '{key}': unknown field '{field}' (expected one of {})",
                            PARAM_FIELDS.join(", ")
                        ))
                    })?;
                if !coef.is_finite() {
                    return Err(err(format!("term '{key}': non-finite coefficient {coef}")));
                }
                terms.push((li, fi, *coef));
            }
            if terms.is_empty() {
                return Err(ModelError::NamedParam {
                    param: p.name,
                    reason: "has no terms".into(),
                });
            }
            params.push(NamedParamSpec {
                name: p.name,
                description: p.description.unwrap_or_default(),
                terms,
            });
        }
        Ok(Self { params })
    }

    /// Names in order.
    pub fn names(&self) -> Vec<String> {
        self.params.iter().map(|p| p.name.clone()).collect()
    }
}
