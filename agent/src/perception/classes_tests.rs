use super::*;
use serde::de::value::{Error, MapDeserializer, SeqDeserializer};
use serde::de::{Deserializer, IntoDeserializer, Visitor};

fn names(list: &[&str]) -> Option<Vec<String>> {
    Some(list.iter().map(|s| s.to_string()).collect())
}

fn map(
    names: Option<Vec<String>>,
    model_to_ours: Option<Vec<u32>>,
) -> Result<ClassMap, ClassError> {
    ClassMap::from_config(&ClassConfig { names, model_to_ours })
}

#[test]
fn default_is_coco_then_drone_then_jackal() {
    let m = ClassMap::default();
    assert_eq!(m.len(), 82);
    assert!(!m.is_empty());
    assert_eq!((m.name(0), m.name(79)), (Some("person"), Some("toothbrush")));
    assert_eq!((m.name(DRONE), m.name(JACKAL_UGV)), (Some("drone"), Some("jackal-UGV")));
    assert_eq!(m.name(82), None);
    assert_eq!((m.id("drone"), m.id("jackal-UGV"), m.id("car")), (Some(80), Some(81), Some(2)));
    assert_eq!((m.id("Jackal-UGV"), m.id("")), (None, None));
    // Identity remap over the 82 classes.
    assert_eq!((m.remap(0), m.remap(81), m.remap(82)), (Some(0), Some(81), None));
    assert_eq!(m.model_classes(), 82);
    assert_eq!(map(None, None), Ok(m));
}

#[test]
fn coco_names_are_yolos() {
    assert_eq!(COCO_NAMES.len(), 80);
    for (i, n) in [(9, "traffic light"), (56, "chair"), (62, "tv"), (78, "hair drier")] {
        assert_eq!(COCO_NAMES[i], n);
    }
}

#[test]
fn two_class_model_maps_onto_drone_and_jackal() {
    let m = map(None, Some(vec![80, 81])).unwrap();
    assert_eq!((m.remap(0), m.remap(1), m.remap(2)), (Some(80), Some(81), None));
    assert_eq!(m.model_classes(), 2);
    assert_eq!(m.check_model(2), Ok(()));
    assert_eq!(m.check_model(1), Ok(()));
    assert_eq!(
        m.check_model(80).unwrap_err().to_string(),
        "the model has 80 classes, but the class map covers only 2"
    );
}

#[test]
fn custom_names_give_their_own_ids() {
    let m = map(names(&["jackal", "drone"]), None).unwrap();
    assert_eq!(
        (m.id("jackal"), m.name(1), m.remap(1), m.remap(2)),
        (Some(0), Some("drone"), Some(1), None)
    );
    assert_eq!(m.names(), ["jackal", "drone"]);
}

#[test]
fn invalid_configs_are_rejected_with_reasons() {
    assert_eq!(map(names(&[]), None), Err(ClassError::NoNames));
    assert_eq!(map(names(&["a", " "]), None), Err(ClassError::EmptyName { index: 1 }));
    assert_eq!(
        map(names(&["a", "b", "a"]), None).unwrap_err().to_string(),
        "class name \"a\" is given to both id 0 and id 2"
    );
    assert_eq!(map(None, Some(vec![])), Err(ClassError::NoMapping));
    assert_eq!(
        map(None, Some(vec![80, 82])).unwrap_err().to_string(),
        "model_to_ours maps model class 1 to id 82, but there are only 82 classes"
    );
    assert_eq!(
        map(None, Some(vec![81, 80, 81])).unwrap_err(),
        ClassError::DuplicateId { id: 81, first: 0, second: 2 }
    );
    let many: Vec<String> = (0..65_537).map(|i| i.to_string()).collect();
    assert_eq!(map(Some(many), None), Err(ClassError::TooManyNames(65_537)));
    let most: Vec<String> = (0..65_536).map(|i| i.to_string()).collect();
    assert_eq!(map(Some(most), None).map(|m| m.len()), Ok(65_536));
}

/// A config value for the test deserializer: a list of names, a list of ids, or absent.
enum V {
    Names(Vec<&'static str>),
    Ids(Vec<u32>),
}

impl<'de> IntoDeserializer<'de, Error> for V {
    type Deserializer = Self;
    fn into_deserializer(self) -> Self {
        self
    }
}

/// serde's value deserializers cannot produce `Some` for an `Option` field, so this one does.
impl<'de> Deserializer<'de> for V {
    type Error = Error;
    fn deserialize_any<W: Visitor<'de>>(self, v: W) -> Result<W::Value, Error> {
        match self {
            V::Names(n) => SeqDeserializer::new(n.into_iter()).deserialize_any(v),
            V::Ids(n) => SeqDeserializer::new(n.into_iter()).deserialize_any(v),
        }
    }
    fn deserialize_option<W: Visitor<'de>>(self, v: W) -> Result<W::Value, Error> {
        v.visit_some(self)
    }
    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf unit
        unit_struct newtype_struct seq tuple tuple_struct map struct enum identifier ignored_any
    }
}

fn parse(fields: Vec<(&'static str, V)>) -> Result<ClassConfig, Error> {
    ClassConfig::deserialize(MapDeserializer::new(fields.into_iter()))
}

#[test]
fn config_deserializes_with_defaults_and_denies_unknown_fields() {
    assert_eq!(parse(vec![]).unwrap(), ClassConfig::default());
    let cfg = parse(vec![("model_to_ours", V::Ids(vec![80, 81]))]).unwrap();
    assert_eq!(cfg, ClassConfig { names: None, model_to_ours: Some(vec![80, 81]) });
    let cfg = parse(vec![("names", V::Names(vec!["a", "b"])), ("model_to_ours", V::Ids(vec![1]))])
        .unwrap();
    assert_eq!(cfg.names, names(&["a", "b"]));
    assert_eq!(ClassMap::from_config(&cfg).unwrap().remap(0), Some(1));
    let e = parse(vec![("model_to_our", V::Ids(vec![1]))]).unwrap_err().to_string();
    assert!(e.contains("unknown field `model_to_our`"), "{e}");
}
