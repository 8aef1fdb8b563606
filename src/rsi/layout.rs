//! The wire structure of one telegram direction, derived once from the
//! controller's Ethernet config.
//!
//! The controller does not send a schema: the SEND/RECEIVE lists of its config
//! *are* the schema. `DEF_` tags stand for fixed elements (`DEF_RIst` →
//! `<RIst X Y Z A B C/>`), dotted user tags `Name.Attr` become attribute `Attr`
//! of element `Name` (several merge into one element), undotted user tags are
//! text elements `<Name>v</Name>`. Every value gets a numbered *slot* so the
//! per-cycle code works on a flat `&[f64]` and never on names.

/// Declared `TYPE` of an element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValueType {
    /// `BOOL`: on the wire `0`/`1` (the robot may send `1.000000`).
    Bool,
    /// `STRING`: text, e.g. `EStr`.
    String,
    /// `LONG`: integer.
    Long,
    /// `DOUBLE` (and `FLOAT`, accepted as a synonym as IPA/Orocos do).
    Double,
}

/// `INDX` of an element.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Index {
    /// `INTERNAL`: bound to system variables, used by `DEF_` tags.
    Internal,
    /// Input/output channel `1..=64` of the RSI Ethernet object.
    Channel(u8),
}

/// Highest channel number of the RSI Ethernet object (reference §1.3, §2.2).
pub const MAX_CHANNEL: u8 = 64;

/// One `ELEMENT` line of SEND or RECEIVE, as written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ElementDecl {
    /// `TAG` as written (`DEF_RIst`, `RKorr.X`, `Stop`).
    pub tag: String,
    /// `TYPE`.
    pub value_type: ValueType,
    /// `INDX`.
    pub index: Index,
    /// `HOLDON` (absent → false): the robot keeps the last value when no valid new one arrives.
    pub holdon: bool,
    /// `UNIT` (KR C2 files; semantics unknown, kept for round-trips).
    pub unit: Option<i32>,
    /// 1-based line of the `<ELEMENT` in the file.
    pub line: usize,
}

/// How the values of one wire element are carried.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ElementShape {
    /// `<Name A="v" B="w"/>`: one slot per attribute.
    Attributes,
    /// `<Name>v</Name>`: exactly one slot.
    Text,
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct ElementDef {
    name: String,
    shape: ElementShape,
    first_slot: usize,
    count: usize,
}

#[derive(Debug, Clone, PartialEq, Eq)]
struct FieldDef {
    element: usize,
    attr: Option<String>,
    value_type: ValueType,
}

/// Ordered wire elements of one direction and the slot table of their values.
///
/// Slots are numbered in wire order (element order of first appearance in the
/// config, attributes in declaration order), so the attributes of one element
/// occupy consecutive slots.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Layout {
    elements: Vec<ElementDef>,
    fields: Vec<FieldDef>,
}

/// One value of the layout, as seen by callers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FieldRef<'a> {
    /// Wire element name, e.g. `RIst`.
    pub element: &'a str,
    /// Attribute name (`X`), `None` for a text element.
    pub attr: Option<&'a str>,
    /// Declared type.
    pub value_type: ValueType,
    /// Index into value arrays.
    pub slot: usize,
}

/// One wire element, as seen by callers (and by the encoder/parser).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ElementRef<'a> {
    /// Wire element name.
    pub name: &'a str,
    /// Attributes or text.
    pub shape: ElementShape,
    /// Slots `first_slot .. first_slot + count` belong to this element.
    pub first_slot: usize,
    /// Number of slots (1 for a text element).
    pub count: usize,
}

impl Layout {
    /// Slot of `element`'s attribute `attr`, or of text element `element` when
    /// `attr` is `None`.
    pub fn slot(&self, element: &str, attr: Option<&str>) -> Option<usize> {
        let e = self.elements.iter().find(|e| e.name == element)?;
        match (e.shape, attr) {
            (ElementShape::Text, None) => Some(e.first_slot),
            (ElementShape::Attributes, Some(a)) => (e.first_slot..e.first_slot + e.count)
                .find(|&s| self.fields.get(s).and_then(|f| f.attr.as_deref()) == Some(a)),
            _ => None,
        }
    }

    /// Slot of a field named as in the gateway config: `Tech.C11` (element and
    /// attribute) or `Delay` (a text element).
    pub(crate) fn slot_named(&self, field: &str) -> Option<usize> {
        match field.split_once('.') {
            Some((element, attr)) => self.slot(element, Some(attr)),
            None => self.slot(field, None),
        }
    }

    /// Number of value slots.
    pub fn slots(&self) -> usize {
        self.fields.len()
    }

    /// Every value in slot order.
    pub fn fields(&self) -> impl Iterator<Item = FieldRef<'_>> {
        (0..self.fields.len()).filter_map(|s| self.field(s))
    }

    /// The value at `slot`.
    pub fn field(&self, slot: usize) -> Option<FieldRef<'_>> {
        let f = self.fields.get(slot)?;
        let e = self.elements.get(f.element)?;
        Some(FieldRef {
            element: &e.name,
            attr: f.attr.as_deref(),
            value_type: f.value_type,
            slot,
        })
    }

    /// Wire elements in order.
    pub fn elements(&self) -> impl Iterator<Item = ElementRef<'_>> {
        self.elements.iter().map(|e| ElementRef {
            name: &e.name,
            shape: e.shape,
            first_slot: e.first_slot,
            count: e.count,
        })
    }

    /// Index of the element whose name equals `name` (bytes, no allocation).
    pub(crate) fn element_index(&self, name: &[u8]) -> Option<usize> {
        self.elements.iter().position(|e| e.name.as_bytes() == name)
    }

    /// [`element_index`](Self::element_index), trying `hint` first (the
    /// parser passes the element after the previous one: telegrams come in
    /// layout order). Names are unique in a layout, so the answer is the same.
    pub(crate) fn element_index_from(&self, name: &[u8], hint: usize) -> Option<usize> {
        if self
            .elements
            .get(hint)
            .is_some_and(|e| short_eq(e.name.as_bytes(), name))
        {
            return Some(hint);
        }
        self.element_index(name)
    }

    pub(crate) fn element_at(&self, index: usize) -> Option<ElementRef<'_>> {
        self.elements.get(index).map(|e| ElementRef {
            name: &e.name,
            shape: e.shape,
            first_slot: e.first_slot,
            count: e.count,
        })
    }

    /// Slot of attribute `attr` within element `index` (bytes, no allocation).
    pub(crate) fn attr_slot(&self, index: usize, attr: &[u8]) -> Option<usize> {
        let e = self.elements.get(index)?;
        (e.first_slot..e.first_slot + e.count).find(|&s| {
            self.fields
                .get(s)
                .and_then(|f| f.attr.as_deref())
                .is_some_and(|a| a.as_bytes() == attr)
        })
    }

    /// [`attr_slot`](Self::attr_slot), trying slot `hint` first (the slot
    /// after the previous attribute: attributes come in declaration order).
    /// Attribute names are unique within an element, so the answer is the same.
    pub(crate) fn attr_slot_from(&self, index: usize, attr: &[u8], hint: usize) -> Option<usize> {
        let e = self.elements.get(index)?;
        if (e.first_slot..e.first_slot + e.count).contains(&hint)
            && self
                .fields
                .get(hint)
                .and_then(|f| f.attr.as_deref())
                .is_some_and(|a| short_eq(a.as_bytes(), attr))
        {
            return Some(hint);
        }
        self.attr_slot(index, attr)
    }

    pub(crate) fn value_type(&self, slot: usize) -> Option<ValueType> {
        self.fields.get(slot).map(|f| f.value_type)
    }
}

/// `a == b` for the short names of a layout, compared inline (a slice `==`
/// calls `memcmp`, which costs more than the names are long).
fn short_eq(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x == y)
}

/// What one config TAG stands for on the wire.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum Expansion {
    /// Text element `<Name>v</Name>`.
    Text(String),
    /// Attributes of element `Name`.
    Attrs(String, Vec<String>),
}

/// Why a TAG cannot be expanded.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum TagProblem {
    UnknownDef,
    BadName(&'static str),
}

const POSE: [&str; 6] = ["X", "Y", "Z", "A", "B", "C"];
const AXES: [&str; 6] = ["A1", "A2", "A3", "A4", "A5", "A6"];
const EXT: [&str; 6] = ["E1", "E2", "E3", "E4", "E5", "E6"];

fn attrs(element: &str, names: &[&str]) -> Expansion {
    Expansion::Attrs(
        element.to_owned(),
        names.iter().map(|s| (*s).to_owned()).collect(),
    )
}

/// Expand a config TAG into its wire element(s) (reference §1.3–1.4).
pub(crate) fn expand_tag(tag: &str) -> Result<Expansion, TagProblem> {
    if let Some(def) = tag.strip_prefix("DEF_") {
        return match def {
            "RIst" | "RSol" => Ok(attrs(def, &POSE)),
            "AIPos" | "ASPos" | "MACur" => Ok(attrs(def, &AXES)),
            "EIPos" | "ESPos" | "MECur" => Ok(attrs(def, &EXT)),
            "Delay" => Ok(attrs("Delay", &["D"])),
            "EStr" => Ok(Expansion::Text("EStr".to_owned())),
            _ => match def.strip_prefix("Tech.") {
                // DEF_Tech.C3 → Tech C31..C310 (function generator 3, 10 parameters)
                Some(generator) if is_tech_generator(generator) => Ok(Expansion::Attrs(
                    "Tech".to_owned(),
                    (1..=10).map(|m| format!("{generator}{m}")).collect(),
                )),
                _ => Err(TagProblem::UnknownDef),
            },
        };
    }
    let mut parts = tag.split('.');
    let element = parts.next().unwrap_or("");
    let attr = parts.next();
    if parts.next().is_some() {
        return Err(TagProblem::BadName("more than one '.'"));
    }
    check_name(element)?;
    if element == "IPOC" {
        return Err(TagProblem::BadName(
            "IPOC is reserved for the cycle counter",
        ));
    }
    match attr {
        None => Ok(Expansion::Text(element.to_owned())),
        Some(a) => {
            check_name(a)?;
            Ok(Expansion::Attrs(element.to_owned(), vec![a.to_owned()]))
        }
    }
}

fn is_tech_generator(generator: &str) -> bool {
    let b = generator.as_bytes();
    b.len() == 2 && (b[0] == b'C' || b[0] == b'T') && (b'1'..=b'6').contains(&b[1])
}

fn check_name(name: &str) -> Result<(), TagProblem> {
    let mut chars = name.chars();
    match chars.next() {
        None => Err(TagProblem::BadName("empty name")),
        Some(c) if !(c.is_ascii_alphabetic() || c == '_') => Err(TagProblem::BadName(
            "a name must start with a letter or '_'",
        )),
        Some(_) if chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-') => Ok(()),
        Some(_) => Err(TagProblem::BadName(
            "a name may only contain letters, digits, '_' and '-'",
        )),
    }
}

/// A declaration that clashes with an earlier one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Conflict {
    /// Index into the declaration list.
    pub decl: usize,
    pub kind: ConflictKind,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum ConflictKind {
    /// The same wire field declared twice; `first` = index of the first declaration.
    Duplicate { field: String, first: usize },
    /// `Name` used both as a text element and as an attribute element.
    TextAndAttributes { element: String, first: usize },
    /// The TAG could not be expanded.
    Tag(TagProblem),
}

/// Build the layout of one direction. Conflicting declarations are reported
/// and skipped (the first declaration wins), so the result is always usable.
pub(crate) fn build(decls: &[ElementDecl]) -> (Layout, Vec<Conflict>) {
    struct Pending {
        name: String,
        shape: ElementShape,
        decl: usize,
        fields: Vec<(Option<String>, ValueType, usize)>,
    }
    let mut pending: Vec<Pending> = Vec::new();
    let mut conflicts = Vec::new();
    for (i, d) in decls.iter().enumerate() {
        let expansion = match expand_tag(&d.tag) {
            Ok(x) => x,
            Err(p) => {
                conflicts.push(Conflict {
                    decl: i,
                    kind: ConflictKind::Tag(p),
                });
                continue;
            }
        };
        let (name, shape, names) = match expansion {
            Expansion::Text(n) => (n, ElementShape::Text, vec![None]),
            Expansion::Attrs(n, a) => (
                n,
                ElementShape::Attributes,
                a.into_iter().map(Some).collect(),
            ),
        };
        let slot = match pending.iter().position(|p| p.name == name) {
            Some(k) => k,
            None => {
                pending.push(Pending {
                    name: name.clone(),
                    shape,
                    decl: i,
                    fields: Vec::new(),
                });
                pending.len() - 1
            }
        };
        let Some(p) = pending.get_mut(slot) else {
            continue;
        };
        if p.shape != shape {
            conflicts.push(Conflict {
                decl: i,
                kind: ConflictKind::TextAndAttributes {
                    element: name,
                    first: p.decl,
                },
            });
            continue;
        }
        // A DEF_ tag that clashes on any attribute is rejected whole.
        if let Some((a, _, first)) = p.fields.iter().find(|(a, _, _)| names.contains(a)) {
            let field = match a {
                Some(a) => format!("{name}.{a}"),
                None => name.clone(),
            };
            conflicts.push(Conflict {
                decl: i,
                kind: ConflictKind::Duplicate {
                    field,
                    first: *first,
                },
            });
            continue;
        }
        p.fields
            .extend(names.into_iter().map(|a| (a, d.value_type, i)));
    }
    let mut layout = Layout::default();
    for p in pending {
        let index = layout.elements.len();
        layout.elements.push(ElementDef {
            name: p.name,
            shape: p.shape,
            first_slot: layout.fields.len(),
            count: p.fields.len(),
        });
        layout
            .fields
            .extend(p.fields.into_iter().map(|(attr, value_type, _)| FieldDef {
                element: index,
                attr,
                value_type,
            }));
    }
    (layout, conflicts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decl(tag: &str, t: ValueType) -> ElementDecl {
        ElementDecl {
            tag: tag.to_owned(),
            value_type: t,
            index: Index::Internal,
            holdon: false,
            unit: None,
            line: 1,
        }
    }

    #[test]
    fn def_tags_expand_to_reference_elements() {
        let (l, c) = build(&[
            decl("DEF_RIst", ValueType::Double),
            decl("DEF_AIPos", ValueType::Double),
            decl("DEF_EIPos", ValueType::Double),
            decl("DEF_Delay", ValueType::Long),
            decl("DEF_Tech.C1", ValueType::Double),
            decl("DEF_EStr", ValueType::String),
        ]);
        assert!(c.is_empty());
        assert_eq!(l.slot("RIst", Some("X")), Some(0));
        assert_eq!(l.slot("RIst", Some("C")), Some(5));
        assert_eq!(l.slot("AIPos", Some("A6")), Some(11));
        assert_eq!(l.slot("EIPos", Some("E1")), Some(12));
        assert_eq!(l.slot("Delay", Some("D")), Some(18));
        assert_eq!(l.slot("Tech", Some("C11")), Some(19));
        assert_eq!(l.slot("Tech", Some("C110")), Some(28));
        assert_eq!(l.slot("EStr", None), Some(29));
        assert_eq!(l.slots(), 30);
        assert_eq!(l.slot("EStr", Some("X")), None);
        assert_eq!(l.slot("RIst", None), None);
    }

    #[test]
    fn dotted_tags_merge_in_order_of_first_appearance() {
        let (l, c) = build(&[
            decl("RKorr.X", ValueType::Double),
            decl("Stop", ValueType::Bool),
            decl("RKorr.Y", ValueType::Double),
        ]);
        assert!(c.is_empty());
        let f: Vec<_> = l.fields().map(|f| (f.element, f.attr, f.slot)).collect();
        assert_eq!(
            f,
            vec![
                ("RKorr", Some("X"), 0),
                ("RKorr", Some("Y"), 1),
                ("Stop", None, 2)
            ]
        );
    }

    #[test]
    fn conflicts_are_reported_and_skipped() {
        let (l, c) = build(&[
            decl("RKorr.X", ValueType::Double),
            decl("RKorr.X", ValueType::Double),
            decl("RKorr", ValueType::Double),
            decl("DEF_Foo", ValueType::Double),
            decl("Tech.C11", ValueType::Double),
            decl("DEF_Tech.C1", ValueType::Double),
        ]);
        assert_eq!(l.slots(), 2);
        let kinds: Vec<_> = c.iter().map(|c| c.decl).collect();
        assert_eq!(kinds, vec![1, 2, 3, 5]);
        assert!(
            matches!(&c[3].kind, ConflictKind::Duplicate { field, first: 4 } if field == "Tech.C11")
        );
    }

    #[test]
    fn bad_names_are_rejected() {
        assert!(expand_tag("a.b.c").is_err());
        assert!(expand_tag("1abc").is_err());
        assert!(expand_tag("RKorr.").is_err());
        assert!(expand_tag("IPOC").is_err());
        assert!(expand_tag("DEF_Tech.C7").is_err());
        assert!(expand_tag("DEF_Tech.T6").is_ok());
    }
}
