//! Golden-fixture tests: inputs shaped like what the reference notes (§3)
//! document real controllers, simulators and drivers to send.

use super::*;
use crate::rsi::config::RsiConfig;
use crate::rsi::layout::Layout;

macro_rules! fixture {
    ($name:literal) => {
        include_bytes!(concat!("../fixtures/", $name)).as_slice()
    };
}

const KRC2: &str = include_str!("../../../rsi_configs/krc2/ethernet_udp.xml");

fn krc2() -> RsiConfig {
    RsiConfig::parse(KRC2, "ethernet_udp.xml").unwrap()
}

fn rob() -> TelegramParser {
    TelegramParser::new(krc2().send_layout(), "Rob")
}

/// A SEND layout with BOOL, LONG and STRING user tags.
fn io_layout() -> Layout {
    let text = r#"<ROOT><CONFIG><IP_NUMBER>1.2.3.4</IP_NUMBER><PORT>1</PORT><SENTYPE>x</SENTYPE></CONFIG>
<SEND><ELEMENTS>
<ELEMENT TAG="Digout.o1" TYPE="BOOL" INDX="1"/>
<ELEMENT TAG="Digout.o2" TYPE="BOOL" INDX="2"/>
<ELEMENT TAG="Digout.o3" TYPE="BOOL" INDX="3"/>
<ELEMENT TAG="DiL" TYPE="LONG" INDX="4"/>
<ELEMENT TAG="Msg" TYPE="STRING" INDX="5"/>
<ELEMENT TAG="Raw" TYPE="STRING" INDX="6"/>
<ELEMENT TAG="Never" TYPE="DOUBLE" INDX="7"/>
</ELEMENTS></SEND></ROOT>"#;
    RsiConfig::parse(text, "io.xml").unwrap().send_layout()
}

fn slot(p: &TelegramParser, e: &str, a: Option<&str>) -> usize {
    p.layout().slot(e, a).unwrap()
}

fn at(bytes: &[u8], needle: &str) -> usize {
    bytes
        .windows(needle.len())
        .position(|w| w == needle.as_bytes())
        .unwrap()
}

#[test]
fn krc2_full_telegram() {
    let mut p = rob();
    let (x, c12, a2, d) = (
        slot(&p, "RIst", Some("X")),
        slot(&p, "Tech", Some("C12")),
        slot(&p, "AIPos", Some("A2")),
        slot(&p, "Delay", Some("D")),
    );
    let t = p.parse(fixture!("rob_krc2_full.xml")).unwrap();
    assert_eq!(t.ipoc(), 123_645_634_563);
    assert_eq!(t.ipoc_text(), b"123645634563");
    assert_eq!(t.root_type(), Some("KUKA"));
    assert!(!t.is_ipoc_only());
    assert_eq!(t.value(x), Some(445.2));
    assert_eq!(t.value(a2), Some(-90.2));
    assert_eq!(t.value(d), Some(0.0));
    assert_eq!(t.value(c12), Some(1.0));
    assert_eq!(t.missing().count(), 0);
    assert_eq!(t.unknown_elements(), 0);
    assert_eq!(t.unknown_attributes(), 0);
}

#[test]
fn missing_optional_element_is_absent_not_an_error() {
    let mut p = rob();
    let c11 = slot(&p, "Tech", Some("C11"));
    let d = slot(&p, "Delay", Some("D"));
    let t = p.parse(fixture!("rob_missing_tech.xml")).unwrap();
    assert_eq!(t.value(d), Some(42.0));
    assert_eq!(t.value(c11), None);
    let missing: Vec<_> = t.missing().collect();
    assert_eq!(missing, (c11..c11 + 10).collect::<Vec<_>>());
}

#[test]
fn type_spelling_and_unknown_extra_element() {
    let mut p = rob();
    let rsol = slot(&p, "RSol", Some("X"));
    let t = p.parse(fixture!("rob_type_kroshu.xml")).unwrap();
    assert_eq!(t.root_type(), Some("KUKA"));
    assert_eq!(t.ipoc(), 0);
    assert_eq!(t.unknown_elements(), 1); // EIPos
    assert_eq!(t.value(rsol), None);
    assert_eq!(t.missing().count(), 6 + 6 + 10); // RSol, ASPos, Tech
}

#[test]
fn shuffled_attributes_and_element_order() {
    let mut p = rob();
    let ids: Vec<usize> = ["X", "Y", "Z", "A", "B", "C"]
        .iter()
        .map(|a| slot(&p, "RIst", Some(a)))
        .collect();
    let a1 = slot(&p, "AIPos", Some("A1"));
    let a6 = slot(&p, "AIPos", Some("A6"));
    let t = p.parse(fixture!("rob_shuffled.xml")).unwrap();
    let got: Vec<f64> = ids.iter().map(|s| t.value(*s).unwrap()).collect();
    assert_eq!(got, vec![1.5, 2.5, 3.5, 4.5, 5.5, 6.5]);
    assert_eq!((t.value(a1), t.value(a6)), (Some(1.0), Some(6.0)));
    assert_eq!(t.root_type(), Some("KUKA"));
    assert_eq!(t.ipoc(), 99);
}

#[test]
fn cr_lf_tab_whitespace_declaration_comment() {
    let mut p = rob();
    let y = slot(&p, "RIst", Some("Y"));
    let d = slot(&p, "Delay", Some("D"));
    let t = p.parse(fixture!("rob_whitespace.xml")).unwrap();
    assert_eq!(t.value(y), Some(2.0));
    assert_eq!(t.value(d), Some(1.0));
    assert_eq!(t.ipoc(), 42);
    assert_eq!(t.ipoc_text(), b"42");
}

#[test]
fn any_decimal_precision() {
    let mut p = rob();
    let x = slot(&p, "RIst", Some("X"));
    let c = slot(&p, "RIst", Some("C"));
    let t = p.parse(fixture!("rob_1_decimal.xml")).unwrap();
    assert_eq!((t.value(x), t.value(c)), (Some(445.2), Some(-90.1)));
    let t = p.parse(fixture!("rob_6_decimals.xml")).unwrap();
    assert_eq!(
        (t.value(x), t.value(c)),
        (Some(445.200001), Some(-90.123457))
    );
}

#[test]
fn sign_exponent_and_bare_point() {
    let mut p = rob();
    let v: Vec<usize> = ["X", "Y", "Z", "A", "B", "C"]
        .iter()
        .map(|a| slot(&p, "RIst", Some(a)))
        .collect();
    let t = p.parse(fixture!("rob_numbers.xml")).unwrap();
    let got: Vec<f64> = v.iter().map(|s| t.value(*s).unwrap()).collect();
    assert_eq!(got, vec![150.0, -0.25, 0.5, 5.0, 7.0, 0.0]);
}

#[test]
fn bool_long_string_fields() {
    let mut p = TelegramParser::new(io_layout(), "Rob");
    let (o1, o2, o3) = (
        slot(&p, "Digout", Some("o1")),
        slot(&p, "Digout", Some("o2")),
        slot(&p, "Digout", Some("o3")),
    );
    let (dil, msg, raw, never) = (
        slot(&p, "DiL", None),
        slot(&p, "Msg", None),
        slot(&p, "Raw", None),
        slot(&p, "Never", None),
    );
    let t = p.parse(fixture!("rob_io.xml")).unwrap();
    assert_eq!(
        (t.value(o1), t.value(o2), t.value(o3)),
        (Some(1.0), Some(0.0), Some(1.0))
    );
    assert_eq!(t.value(dil), Some(125.0));
    assert_eq!(t.text(msg), Some("a < b & c!"));
    assert_eq!(t.value(msg), None);
    assert_eq!(t.text(raw), Some(" plain "));
    assert_eq!(t.text(dil), None);
    assert_eq!(t.missing().collect::<Vec<_>>(), vec![never]);
}

#[test]
fn unknown_elements_attributes_comments_pi_ignored_and_counted() {
    let mut p = rob();
    let c = slot(&p, "RIst", Some("C"));
    let t = p.parse(fixture!("rob_unknown.xml")).unwrap();
    assert_eq!(t.value(c), Some(6.0));
    assert_eq!(t.unknown_elements(), 2); // GearTorque, Foo (its child is inside it)
    assert_eq!(t.unknown_attributes(), 1); // RIst Q
    assert_eq!(t.ipoc(), 5);
}

#[test]
fn ipoc_only_first_telegram_of_rsi_2_2() {
    let mut p = rob();
    let n = p.layout().slots();
    let t = p.parse(fixture!("rob_ipoc_only.xml")).unwrap();
    assert!(t.is_ipoc_only());
    assert_eq!(t.ipoc(), 123);
    assert_eq!(t.missing().count(), n);
    let t = p.parse(fixture!("rob_krc2_full.xml")).unwrap();
    assert!(!t.is_ipoc_only());
}

#[test]
fn rejections_name_variant_offset_and_field() {
    let mut p = rob();
    let cases: &[(&[u8], &str)] = &[
        (fixture!("rej_no_ipoc.xml"), "</Rob>"),
        (fixture!("rej_ipoc_negative.xml"), "-5"),
        (fixture!("rej_ipoc_overflow.xml"), "1844"),
        (fixture!("rej_ipoc_text.xml"), "12a"),
        (fixture!("rej_duplicate_ipoc.xml"), "<IPOC>2"),
        (fixture!("rej_non_numeric.xml"), "abc"),
        (fixture!("rej_comma.xml"), "1,5"),
        (fixture!("rej_nan.xml"), "nan"),
        (fixture!("rej_inf.xml"), "-inf"),
        (fixture!("rej_overflow.xml"), "1e400"),
        (fixture!("rej_doctype.xml"), "<!DOCTYPE"),
        (fixture!("rej_entity.xml"), "&x;"),
        (fixture!("rej_wrong_root.xml"), "<Sen"),
        (fixture!("rej_truncated.xml"), "</IP"),
        (fixture!("rej_mismatched.xml"), "</Foo>"),
        (fixture!("rej_trailing.xml"), "junk"),
        (fixture!("rej_duplicate_attr.xml"), "2\"/>"),
        (fixture!("rej_duplicate_element.xml"), "2\"/>"),
    ];
    let mut got = Vec::new();
    for (bytes, needle) in cases {
        let e = p.parse(bytes).unwrap_err();
        let mut expected = at(bytes, needle);
        if needle.starts_with("</Rob") {
            expected += "</Rob>".len(); // NoIpoc reports the end of the root
        }
        if needle.ends_with("\"/>") {
            expected = at(bytes, needle); // the value's offset
        }
        assert_eq!(
            e.offset(),
            expected,
            "{e} in {}",
            String::from_utf8_lossy(bytes)
        );
        got.push(e);
    }
    use TelegramError as E;
    let n = |s: &str| XmlName::new(s);
    assert!(matches!(got[0], E::NoIpoc { .. }));
    assert!(matches!(got[1], E::BadIpoc { .. }));
    assert!(matches!(got[2], E::BadIpoc { .. }));
    assert!(matches!(got[3], E::BadIpoc { .. }));
    assert!(matches!(got[4], E::DuplicateIpoc { .. }));
    assert_eq!(
        got[5],
        E::NotNumeric {
            offset: got[5].offset(),
            element: n("RIst"),
            attr: n("X")
        }
    );
    assert!(matches!(got[6], E::NotNumeric { .. }));
    assert_eq!(
        got[7],
        E::NotFinite {
            offset: got[7].offset(),
            element: n("RIst"),
            attr: n("Y")
        }
    );
    assert_eq!(
        got[8],
        E::NotFinite {
            offset: got[8].offset(),
            element: n("Delay"),
            attr: n("D")
        }
    );
    assert!(matches!(got[9], E::NotFinite { .. }));
    assert!(matches!(got[10], E::Doctype { .. }));
    assert_eq!(
        got[11],
        E::Entity {
            offset: got[11].offset(),
            name: n("x")
        }
    );
    assert_eq!(
        got[12],
        E::WrongRoot {
            offset: 0,
            expected: "Rob",
            found: n("Sen")
        }
    );
    assert!(matches!(got[13], E::Truncated { .. }));
    assert_eq!(
        got[14],
        E::MismatchedEnd {
            offset: got[14].offset(),
            expected: n("Bar"),
            found: n("Foo")
        }
    );
    assert!(matches!(got[15], E::TrailingGarbage { .. }));
    assert_eq!(
        got[16],
        E::DuplicateField {
            offset: got[16].offset(),
            element: n("RIst"),
            attr: n("X")
        }
    );
    assert_eq!(
        got[17],
        E::DuplicateField {
            offset: got[17].offset(),
            element: n("Delay"),
            attr: n("D")
        }
    );
    // messages carry offset and names
    assert_eq!(
        got[5].to_string(),
        format!("byte {}: RIst.X: value is not a number", got[5].offset())
    );
}

#[test]
fn rejects_oversize_and_non_utf8() {
    let mut p = rob();
    let mut big = b"<Rob TYPE=\"KUKA\"><IPOC>1</IPOC>".to_vec();
    big.resize(MAX_TELEGRAM_LEN + 1, b' ');
    assert_eq!(
        p.parse(&big).unwrap_err(),
        TelegramError::TooLarge {
            len: MAX_TELEGRAM_LEN + 1,
            max: MAX_TELEGRAM_LEN
        }
    );
    let bad = b"<Rob TYPE=\"K\xffA\"><IPOC>1</IPOC></Rob>";
    assert_eq!(
        p.parse(bad).unwrap_err(),
        TelegramError::NotUtf8 { offset: 12 }
    );
}

#[test]
fn more_malformed_inputs() {
    let mut p = rob();
    for (input, want) in [
        ("", "Truncated"),
        ("   ", "Truncated"),
        ("<Rob TYPE=\"KUKA\"/>", "NoIpoc"),
        (
            "<Rob TYPE=\"KUKA\"><IPOC>1</IPOC></Rob><Rob/>",
            "TrailingGarbage",
        ),
        ("<Rob TYPE=\"KUKA\"><IPOC/></Rob>", "BadIpoc"),
        ("<Rob TYPE=\"KUKA\"><IPOC></IPOC></Rob>", "BadIpoc"),
        ("<Rob TYPE=\"KUKA\"><IPOC>1</IPOC>", "Truncated"),
        ("<Rob TYPE=\"KUKA\"><IPOC>1</IPOCX></Rob>", "MismatchedEnd"),
        ("<Rob TYPE=\"KUKA\">x<IPOC>1</IPOC></Rob>", "Malformed"),
        ("<Rob TYPE=\"KUKA><IPOC>1</IPOC></Rob>", "Truncated"),
        ("<Rob TYPE=KUKA><IPOC>1</IPOC></Rob>", "Malformed"),
        ("<Rob TYPE=\"KUKA\"><IPOC>1</IPOC></Sen>", "MismatchedEnd"),
        ("<Rob TYPE=\"KUKA\"><1x/><IPOC>1</IPOC></Rob>", "Malformed"),
        (
            "<Rob TYPE=\"KUKA\"><RIst X=\"1 &amp\"/><IPOC>1</IPOC></Rob>",
            "Malformed",
        ),
        ("<Rob TYPE=\"&bogus;\"><IPOC>1</IPOC></Rob>", "Entity"),
        ("<Rob TYPE=\"KUKA\"><IPOC>1<x/></IPOC></Rob>", "Malformed"),
        (
            "<Rob TYPE=\"KUKA\"><![CDATA[x]]><IPOC>1</IPOC></Rob>",
            "Malformed",
        ),
    ] {
        let e = p.parse(input.as_bytes()).unwrap_err();
        assert!(format!("{e:?}").starts_with(want), "{input}: {e:?}");
    }
    let deep = format!(
        "<Rob TYPE=\"KUKA\">{}{}<IPOC>1</IPOC></Rob>",
        "<a>".repeat(MAX_DEPTH),
        "</a>".repeat(MAX_DEPTH)
    );
    assert!(matches!(
        p.parse(deep.as_bytes()),
        Err(TelegramError::TooDeep { .. })
    ));
    let ok = format!(
        "<Rob TYPE=\"KUKA\">{}{}<IPOC>1</IPOC></Rob>",
        "<a>".repeat(MAX_DEPTH - 1),
        "</a>".repeat(MAX_DEPTH - 1)
    );
    assert!(p.parse(ok.as_bytes()).is_ok());
}

#[test]
fn values_of_a_previous_telegram_are_forgotten() {
    let mut p = rob();
    let c11 = slot(&p, "Tech", Some("C11"));
    assert_eq!(
        p.parse(fixture!("rob_krc2_full.xml")).unwrap().value(c11),
        Some(15.0)
    );
    assert_eq!(
        p.parse(fixture!("rob_missing_tech.xml"))
            .unwrap()
            .value(c11),
        None
    );
}

fn sen_encoder(decimals: u8) -> TelegramEncoder {
    let c = krc2();
    TelegramEncoder::new(c.receive_layout(), "Sen", "Type", &c.sentype, decimals)
}

#[test]
fn encoder_golden_sen() {
    let mut e = sen_encoder(4);
    let l = e.layout().clone();
    e.set_text(l.slot("EStr", None).unwrap(), "ok & <fine>");
    let mut v = vec![0.0; l.slots()];
    v[..6].copy_from_slice(&[0.125, -2.0625, 1.00006, 0.0, -0.00004, 1.5]);
    v[l.slot("Stop", None).unwrap()] = 1.0;
    let mut out = Vec::new();
    assert_eq!(e.encode(b"0000012345", &v, &mut out), 0);
    assert_eq!(out, fixture!("sen_krc2.xml"));
    // the mock controller validates the reply with the same parser
    let mut p = TelegramParser::new(l.clone(), "Sen");
    let t = p.parse(&out).unwrap();
    assert_eq!(t.root_type(), Some("ImFree"));
    assert_eq!(t.ipoc_text(), b"0000012345");
    assert_eq!(t.text(l.slot("EStr", None).unwrap()), Some("ok & <fine>"));
    assert_eq!(t.value(l.slot("Stop", None).unwrap()), Some(1.0));
}

#[test]
fn encoder_golden_mock_rob_with_6_decimals() {
    let c = krc2();
    let l = c.send_layout();
    let mut e = TelegramEncoder::new(l.clone(), "Rob", "TYPE", "KUKA", 6);
    let mut v = vec![0.0; l.slots()];
    v[..6].copy_from_slice(&[445.25, -12.5, 780.0, 180.0, 0.0, 90.0]);
    v[l.slot("Delay", Some("D")).unwrap()] = 3.2;
    v[l.slot("Tech", Some("C11")).unwrap()] = 15.0;
    v[l.slot("Tech", Some("C12")).unwrap()] = 1.0;
    let mut out = Vec::new();
    e.encode_with_ipoc(123_645_634_563, &v, &mut out);
    assert_eq!(
        String::from_utf8_lossy(&out),
        String::from_utf8_lossy(fixture!("rob_mock_6.xml"))
    );
}

#[test]
fn encoder_never_writes_non_finite_values() {
    let mut e = sen_encoder(1);
    let n = e.layout().slots();
    let mut out = Vec::new();
    let mut v = vec![0.0; n];
    v[0] = 2.5;
    e.encode(b"1", &v, &mut out);
    v[0] = f64::NAN;
    v[1] = f64::INFINITY;
    assert_eq!(e.encode(b"2", &v, &mut out), 2);
    let s = String::from_utf8(out.clone()).unwrap();
    assert!(
        s.starts_with("<Sen Type=\"ImFree\"><RKorr X=\"2.5\" Y=\"0.0\" Z=\"0.0\""),
        "{s}"
    );
    // a short slice: the rest held as well
    assert_eq!(e.encode(b"3", &[], &mut out), n - 1); // EStr is text, not counted
    assert_eq!(e.substitutions(), 2 + (n as u64 - 1));
    assert!(String::from_utf8(out).unwrap().contains("X=\"2.5\""));
}

#[test]
fn encoder_text_is_truncated_and_sanitised() {
    let mut e = sen_encoder(0);
    let estr = e.layout().slot("EStr", None).unwrap();
    e.set_text(estr, &"é".repeat(MAX_TEXT_LEN));
    e.set_text(0, "ignored: not a STRING slot");
    let mut out = Vec::new();
    e.encode(b"1", &[0.0; 8], &mut out);
    let s = String::from_utf8(out).unwrap();
    let text = s
        .split("<EStr>")
        .nth(1)
        .unwrap()
        .split("</EStr>")
        .next()
        .unwrap();
    assert_eq!(text.len(), MAX_TEXT_LEN);
    e.set_text(estr, "a\nb\u{7}");
    let mut out = Vec::new();
    e.encode(b"1", &[0.0; 8], &mut out);
    assert!(
        String::from_utf8(out)
            .unwrap()
            .contains("<EStr>a b </EStr>")
    );
}

#[test]
fn encoder_long_and_bool_and_ipoc_sanitising() {
    let l = io_layout();
    let mut e = TelegramEncoder::new(l.clone(), "Rob", "TYPE", "KUKA", 3);
    let mut v = vec![0.0; l.slots()];
    v[0] = 0.4; // BOOL non-zero → 1
    v[3] = -7.6; // LONG rounds
    let mut out = Vec::new();
    e.encode(b"12<x>3", &v, &mut out);
    let s = String::from_utf8(out).unwrap();
    assert!(s.contains("<Digout o1=\"1\" o2=\"0\" o3=\"0\"/><DiL>-8</DiL><Msg></Msg><Raw></Raw><Never>0.000</Never>"), "{s}");
    assert!(s.ends_with("<IPOC>123</IPOC></Rob>"), "{s}");
}

mod properties {
    use super::*;
    use proptest::prelude::*;

    /// Applies `edits` (position, byte, kind: 0 overwrites, 1 inserts, 2 removes) to
    /// `bytes`, the byte chosen among quotes, markup and number characters.
    fn mutate(bytes: &mut Vec<u8>, edits: Vec<(usize, u8, u8)>) {
        let pick = b"\"' =/<>&;.-1eE\t";
        for (pos, byte, kind) in edits {
            let i = pos % (bytes.len() + 1);
            let byte = pick[usize::from(byte) % pick.len()];
            match kind {
                0 if i < bytes.len() => bytes[i] = byte,
                1 => bytes.insert(i, byte),
                _ if i < bytes.len() => {
                    bytes.remove(i);
                }
                _ => {}
            }
        }
    }

    /// `bytes` with `"` and `'` swapped: every byte offset kept, but a telegram takes
    /// the general attribute path instead of the one-pass one.
    fn swap_quotes(bytes: &[u8]) -> Vec<u8> {
        bytes
            .iter()
            .map(|&b| match b {
                b'"' => b'\'',
                b'\'' => b'"',
                b => b,
            })
            .collect()
    }

    /// An error as the agreement properties compare it: its offset, and its text with
    /// the quotes unified (an error may quote the input, a name with a quote in it).
    fn unified(e: TelegramError) -> (usize, String) {
        (e.offset(), e.to_string().replace('\'', "\""))
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, .. ProptestConfig::default() })]

        #[test]
        fn parse_never_panics_on_arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
            let mut p = rob();
            let _ = p.parse(&bytes);
        }

        #[test]
        fn parse_never_panics_on_mutated_telegrams(
            which in 0usize..4,
            edits in proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..3), 1..8),
        ) {
            let base: &[u8] = match which {
                0 => fixture!("rob_krc2_full.xml"),
                1 => fixture!("rob_whitespace.xml"),
                2 => fixture!("rob_unknown.xml"),
                _ => fixture!("rob_io.xml"),
            };
            let mut bytes = base.to_vec();
            for (pos, byte, kind) in edits {
                let i = pos % (bytes.len() + 1);
                match kind {
                    0 if i < bytes.len() => bytes[i] = byte,
                    1 => bytes.insert(i, byte),
                    _ if i < bytes.len() => { bytes.remove(i); }
                    _ => {}
                }
            }
            let mut p = rob();
            let _ = p.parse(&bytes);
            let mut q = TelegramParser::new(io_layout(), "Rob");
            let _ = q.parse(&bytes);
        }

        /// The one-pass paths (the canonical template, plain `key="value"`
        /// tags) and quick-xml's attribute parser agree: swapping `"` and `'`
        /// keeps every byte offset but sends the telegram through the general
        /// path, so both parses must give the same values or the same error
        /// (offset included).
        #[test]
        fn plain_and_general_attribute_paths_agree(
            which in 0usize..3,
            edits in proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..3), 0..6),
        ) {
            let base: &[u8] = match which {
                0 => fixture!("rob_krc2_full.xml"),
                1 => fixture!("rob_whitespace.xml"),
                _ => fixture!("rob_missing_tech.xml"),
            };
            let mut bytes = base.to_vec();
            mutate(&mut bytes, edits);
            let swapped = swap_quotes(&bytes);
            let (mut p, mut q) = (rob(), rob());
            // `p` has read the unmutated telegram first, as a parser in service
            // has read the previous cycle's: the one-pass path's memory of it
            // must not change what it makes of this one.
            let _ = p.parse(base);
            let summary = |t: Result<Telegram<'_>, TelegramError>| {
                t.map(|t| {
                    let values: Vec<(Option<u64>, bool)> = (0..t.layout().slots())
                        .map(|s| (t.value(s).map(f64::to_bits), t.present(s)))
                        .collect();
                    (
                        (t.ipoc(), t.ipoc_text().to_vec(), t.is_ipoc_only()),
                        values,
                        (t.unknown_elements(), t.unknown_attributes()),
                        t.root_type().map(|r| r.replace('\'', "\"")),
                    )
                })
            };
            let a = summary(p.parse(&bytes)).map_err(unified);
            let b = summary(q.parse(&swapped)).map_err(unified);
            prop_assert_eq!(a, b);
        }

        /// The same for the reply direction (`<Sen>`: text elements, STRING,
        /// BOOL) with the texts compared too.
        #[test]
        fn canonical_and_general_paths_agree_on_replies(
            edits in proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..3), 0..6),
            estr in "[a-z &;<>]{0,12}",
        ) {
            let c = krc2();
            let layout = c.receive_layout();
            let mut e = TelegramEncoder::new(layout.clone(), "Sen", "Type", &c.sentype, 4);
            if let Some(slot) = layout.slot("EStr", None) {
                e.set_text(slot, &estr);
            }
            let mut bytes = Vec::new();
            e.encode(b"123", &[0.5, -1.25, 3.0, 0.0, 1e-3, 2.0, 0.0, 1.0], &mut bytes);
            let original = bytes.clone();
            mutate(&mut bytes, edits);
            let swapped = swap_quotes(&bytes);
            let mut p = TelegramParser::new(layout.clone(), "Sen");
            let _ = p.parse(&original);
            let mut q = TelegramParser::new(layout.clone(), "Sen");
            let summary = |t: Result<Telegram<'_>, TelegramError>| {
                t.map(|t| {
                    let values: Vec<(Option<u64>, Option<String>)> = (0..t.layout().slots())
                        .map(|s| (
                            t.value(s).map(f64::to_bits),
                            t.text(s).map(|x| x.replace('\'', "\"")),
                        ))
                        .collect();
                    (t.ipoc(), values, t.unknown_elements(), t.unknown_attributes(), t.is_ipoc_only())
                })
            };
            let a = summary(p.parse(&bytes)).map_err(unified);
            let b = summary(q.parse(&swapped)).map_err(unified);
            prop_assert_eq!(a, b);
        }

        /// What an encoder remembers from the previous telegram (the bytes of
        /// unchanged values) never changes the next one: a used encoder and a
        /// fresh one write the same bytes.
        #[test]
        fn encoder_memory_does_not_change_the_output(
            a in proptest::collection::vec(prop_oneof![Just(0.0), Just(1.5), -1.0e4f64..1.0e4], 8),
            b in proptest::collection::vec(prop_oneof![Just(0.0), Just(1.5), -1.0e4f64..1.0e4], 8),
            decimals in 0u8..=6,
        ) {
            let mut used = sen_encoder(decimals);
            let mut fresh = sen_encoder(decimals);
            let (mut x, mut y) = (Vec::new(), Vec::new());
            used.encode(b"1", &a, &mut x);
            used.encode(b"2", &b, &mut x);
            fresh.encode(b"2", &b, &mut y);
            prop_assert_eq!(x, y);
        }

        /// The same with values that moved a little since the last telegram
        /// (a robot creeping): most print as before, some cross a rounding
        /// boundary, sign changes near zero included.
        #[test]
        fn encoder_memory_of_values_that_moved_a_little_does_not_change_the_output(
            a in proptest::collection::vec(prop_oneof![Just(0.0), Just(-0.0), Just(2.5e-5), -1.0e4f64..1.0e4], 8),
            moves in proptest::collection::vec(prop_oneof![Just(0.0), -1.0e-4f64..1.0e-4, -1.0e-9f64..1.0e-9], 8),
            decimals in 0u8..=6,
        ) {
            let b: Vec<f64> = a.iter().zip(&moves).map(|(v, d)| v + d).collect();
            let mut used = sen_encoder(decimals);
            let mut fresh = sen_encoder(decimals);
            let (mut x, mut y) = (Vec::new(), Vec::new());
            used.encode(b"1", &a, &mut x);
            x.clear();
            used.encode(b"2", &b, &mut x);
            fresh.encode(b"2", &b, &mut y);
            prop_assert_eq!(x, y);
        }

        #[test]
        fn encode_parse_round_trip(
            values in proptest::collection::vec(-1.0e6f64..1.0e6, 6),
            stop in any::<bool>(),
            decimals in 0u8..=9,
            ipoc in "[0-9]{1,19}",
            text in "[ -~]{0,40}",
        ) {
            let mut e = sen_encoder(decimals);
            let l = e.layout().clone();
            let (estr, stop_slot) = (l.slot("EStr", None).unwrap(), l.slot("Stop", None).unwrap());
            e.set_text(estr, &text);
            let mut v = values.clone();
            v.resize(l.slots(), 0.0);
            v[stop_slot] = if stop { 1.0 } else { 0.0 };
            let mut out = Vec::new();
            prop_assert_eq!(e.encode(ipoc.as_bytes(), &v, &mut out), 0);
            let mut p = TelegramParser::new(l, "Sen");
            let t = p.parse(&out).unwrap();
            prop_assert_eq!(t.ipoc_text(), ipoc.as_bytes());
            prop_assert_eq!(t.ipoc(), ipoc.parse::<u64>().unwrap());
            let resolution = 0.5 * 10f64.powi(-i32::from(decimals));
            for (s, want) in values.iter().enumerate() {
                let got = t.value(s).unwrap();
                prop_assert!((got - want).abs() <= resolution * (1.0 + 1e-9) + want.abs() * 1e-15,
                    "slot {} sent {} got {} ({} decimals)", s, want, got, decimals);
            }
            prop_assert_eq!(t.value(stop_slot), Some(if stop { 1.0 } else { 0.0 }));
            prop_assert_eq!(t.text(estr), Some(text.as_str()));
        }
    }
}
