//! The class map: our class ids and names, and the remap from a model's class indices to them.
//!
//! Our ids are those of the paper's reference and of the wire protocol: COCO's 80 classes
//! (0–79, in YOLO's order), then 80 "drone" and 81 "jackal-UGV". A model fine-tuned on the
//! reference's 82 classes needs no config. A model trained on other classes maps its indices
//! with `model_to_ours`, e.g. a two-class `[drone, jackal]` model with `model_to_ours = [80, 81]`.

use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// COCO's 80 class names, in the order of YOLOv5/v7/v8's `coco.yaml`.
#[rustfmt::skip]
pub const COCO_NAMES: [&str; 80] = [
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat",
    "traffic light", "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog",
    "horse", "sheep", "cow", "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella",
    "handbag", "tie", "suitcase", "frisbee", "skis", "snowboard", "sports ball", "kite",
    "baseball bat", "baseball glove", "skateboard", "surfboard", "tennis racket", "bottle",
    "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple", "sandwich", "orange",
    "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch", "potted plant",
    "bed", "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard", "cell phone",
    "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors",
    "teddy bear", "hair drier", "toothbrush",
];

/// Our id of the drone class in the reference map.
pub const DRONE: u32 = 80;
/// Our id of the jackal-UGV class (the paper's landmark) in the reference map.
pub const JACKAL_UGV: u32 = 81;

/// The class map as configured. Both fields optional: names default to the reference's 82, and
/// without `model_to_ours` the model's index is our id.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClassConfig {
    /// Our class names; index = id.
    pub names: Option<Vec<String>>,
    /// Our id for each of the model's class indices.
    pub model_to_ours: Option<Vec<u32>>,
}

/// A class configuration that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ClassError {
    /// `names` is an empty list.
    #[error("class names list is empty")]
    NoNames,
    /// More names than a `u16` class id (the protocol's) can number.
    #[error("{0} class names; at most 65536 fit the protocol's u16 class id")]
    TooManyNames(usize),
    /// A name is empty or only whitespace.
    #[error("class name {index} is empty")]
    EmptyName {
        /// Its id.
        index: usize,
    },
    /// Two ids have the same name.
    #[error("class name {name:?} is given to both id {first} and id {second}")]
    DuplicateName {
        /// The name.
        name: String,
        /// The first id.
        first: usize,
        /// The second id.
        second: usize,
    },
    /// `model_to_ours` is an empty list.
    #[error("model_to_ours is empty")]
    NoMapping,
    /// `model_to_ours` names an id beyond the names.
    #[error("model_to_ours maps model class {model} to id {id}, but there are only {len} classes")]
    IdOutOfRange {
        /// The model's class index.
        model: usize,
        /// Our id it was mapped to.
        id: u32,
        /// Number of our classes.
        len: usize,
    },
    /// Two model classes map to the same id.
    #[error("model_to_ours maps both model class {first} and {second} to id {id}")]
    DuplicateId {
        /// Our id.
        id: u32,
        /// The first model class.
        first: usize,
        /// The second model class.
        second: usize,
    },
    /// The model has classes the map does not cover.
    #[error("the model has {model} classes, but the class map covers only {mapped}")]
    ModelClasses {
        /// The model's class count.
        model: usize,
        /// Model classes the map covers.
        mapped: usize,
    },
}

/// Names, ids, and the model → ours remap, validated.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassMap {
    names: Vec<String>,
    ids: HashMap<String, u32>,
    model_to_ours: Option<Vec<u32>>,
}

impl Default for ClassMap {
    /// The reference map: COCO 0–79, drone 80, jackal-UGV 81, identity remap.
    fn default() -> Self {
        // Built directly: the reference names are known valid (a test checks it is what
        // `from_config` of the default config gives).
        let names = reference_names();
        let ids = names.iter().enumerate().map(|(i, n)| (n.clone(), i as u32)).collect();
        Self { names, ids, model_to_ours: None }
    }
}

/// The reference's 82 names.
fn reference_names() -> Vec<String> {
    COCO_NAMES.iter().copied().chain(["drone", "jackal-UGV"]).map(String::from).collect()
}

impl ClassMap {
    /// Builds and validates the map: names non-empty and unique, at most 65536; the remap
    /// non-empty, in range and one-to-one (two model classes on one id would let NMS, which runs
    /// on our ids, suppress across what the model told apart).
    pub fn from_config(cfg: &ClassConfig) -> Result<Self, ClassError> {
        let names = cfg.names.clone().unwrap_or_else(reference_names);
        if names.is_empty() {
            return Err(ClassError::NoNames);
        }
        if names.len() > usize::from(u16::MAX) + 1 {
            return Err(ClassError::TooManyNames(names.len()));
        }
        let mut ids: HashMap<String, u32> = HashMap::with_capacity(names.len());
        for (i, name) in names.iter().enumerate() {
            if name.trim().is_empty() {
                return Err(ClassError::EmptyName { index: i });
            }
            // i < 65536 by the check above.
            if let Some(&first) = ids.get(name) {
                return Err(ClassError::DuplicateName {
                    name: name.clone(),
                    first: first as usize,
                    second: i,
                });
            }
            ids.insert(name.clone(), i as u32);
        }
        if let Some(map) = &cfg.model_to_ours {
            if map.is_empty() {
                return Err(ClassError::NoMapping);
            }
            let mut seen: HashMap<u32, usize> = HashMap::with_capacity(map.len());
            for (model, &id) in map.iter().enumerate() {
                if id as usize >= names.len() {
                    return Err(ClassError::IdOutOfRange { model, id, len: names.len() });
                }
                if let Some(&first) = seen.get(&id) {
                    return Err(ClassError::DuplicateId { id, first, second: model });
                }
                seen.insert(id, model);
            }
        }
        Ok(Self { names, ids, model_to_ours: cfg.model_to_ours.clone() })
    }

    /// Our id of a class name (exact, case-sensitive).
    pub fn id(&self, name: &str) -> Option<u32> {
        self.ids.get(name).copied()
    }

    /// The name of one of our ids.
    pub fn name(&self, id: u32) -> Option<&str> {
        self.names.get(id as usize).map(String::as_str)
    }

    /// Number of our classes.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Always false: a map has at least one class.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Our names, index = id.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Our id for a model class index; `None` when the map does not cover it.
    pub fn remap(&self, model_class: u32) -> Option<u32> {
        match &self.model_to_ours {
            Some(map) => map.get(model_class as usize).copied(),
            None => (model_class < self.names.len() as u32).then_some(model_class),
        }
    }

    /// How many model class indices the map covers (0..n).
    pub fn model_classes(&self) -> usize {
        self.model_to_ours.as_ref().map_or(self.names.len(), Vec::len)
    }

    /// Checks, at model load, that every class of a model with `model_classes` classes has an
    /// id; a model with fewer classes than the map covers is fine.
    pub fn check_model(&self, model_classes: usize) -> Result<(), ClassError> {
        let mapped = self.model_classes();
        if model_classes > mapped {
            return Err(ClassError::ModelClasses { model: model_classes, mapped });
        }
        Ok(())
    }
}

#[cfg(test)]
#[path = "classes_tests.rs"]
mod tests;
