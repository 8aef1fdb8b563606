use super::*;

const KRC2_UDP: &str = include_str!("../../rsi_configs/krc2/ethernet_udp.xml");
const KRC2_TCP: &str = include_str!("../../rsi_configs/krc2/ethernet_tcp.xml");
const KRC4: &str = include_str!("../../rsi_configs/krc4/ethernet.xml");

/// Reference §1.3/§1.4: the shipped KR C2 file yields the documented wire elements.
#[test]
fn shipped_krc2_udp() {
    let c = RsiConfig::parse(KRC2_UDP, "ethernet_udp.xml").unwrap();
    assert_eq!(c.ip, Ipv4Addr::new(127, 0, 0, 1));
    assert_eq!(c.port, 49152);
    assert_eq!(c.protocol, Protocol::Udp);
    assert!(c.protocol_declared);
    assert_eq!(c.sentype, "ImFree");
    assert!(!c.protocol_length);
    assert!(!c.only_send);
    assert_eq!(c.send.len(), 6);
    assert_eq!(c.receive.len(), 8);
    let rkx = &c.receive[0];
    assert_eq!(rkx.tag, "RKorr.X");
    assert_eq!(rkx.index, Index::Channel(1));
    assert!(rkx.holdon);
    assert_eq!(rkx.unit, Some(1));
    let stop = &c.receive[7];
    assert_eq!(
        (stop.value_type, stop.index, stop.holdon),
        (ValueType::Bool, Index::Channel(7), false)
    );

    let s = c.send_layout();
    // 4 poses of 6 values, Delay, 10 Tech parameters
    assert_eq!(s.slots(), 4 * 6 + 1 + 10);
    assert_eq!(s.slot("RIst", Some("X")), Some(0));
    assert_eq!(s.slot("RSol", Some("C")), Some(11));
    assert_eq!(s.slot("ASPos", Some("A6")), Some(23));
    assert_eq!(s.slot("Delay", Some("D")), Some(24));
    assert_eq!(s.slot("Tech", Some("C11")), Some(25));
    assert_eq!(s.slot("Tech", Some("C12")), Some(26));
    let r = c.receive_layout();
    assert_eq!(r.slots(), 8);
    assert_eq!(r.slot("RKorr", Some("C")), Some(5));
    assert_eq!(r.slot("EStr", None), Some(6));
    assert_eq!(r.slot("Stop", None), Some(7));
    assert_eq!(r.field(6).map(|f| f.value_type), Some(ValueType::String));
}

#[test]
fn shipped_krc2_tcp() {
    let c = RsiConfig::parse(KRC2_TCP, "ethernet_tcp.xml").unwrap();
    assert_eq!(c.port, 49153);
    assert_eq!(c.protocol, Protocol::Tcp);
    assert_eq!(
        c.send_layout(),
        RsiConfig::parse(KRC2_UDP, "u").unwrap().send_layout()
    );
}

/// Reference §2.2: KR C4 files have no PROTOCOL → UDP, not declared.
#[test]
fn shipped_krc4() {
    let c = RsiConfig::parse(KRC4, "ethernet.xml").unwrap();
    assert_eq!(c.protocol, Protocol::Udp);
    assert!(!c.protocol_declared);
    assert!(c.send.iter().all(|d| d.unit.is_none()));
    let k2 = RsiConfig::parse(KRC2_UDP, "u").unwrap();
    assert_eq!(c.send_layout(), k2.send_layout());
    assert_eq!(c.receive_layout(), k2.receive_layout());
}

#[test]
fn load_reads_a_file_and_names_it() {
    let dir = std::env::temp_dir().join(format!("forcegate-rsi-cfg-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("x.xml");
    std::fs::write(&p, KRC4).unwrap();
    let c = RsiConfig::load(&p).unwrap();
    assert_eq!(c.origin, p.display().to_string());
    let missing = dir.join("nope.xml");
    let e = RsiConfig::load(&missing).unwrap_err();
    assert!(e.to_string().contains("nope.xml"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A minimal config with one SEND and one RECEIVE list; `{cfg}`, `{send}`, `{recv}` replaced.
fn doc(cfg: &str, send: &str, recv: &str) -> String {
    format!(
        "<ROOT>\n<CONFIG>\n{cfg}\n</CONFIG>\n<SEND>\n<ELEMENTS>\n{send}\n</ELEMENTS>\n</SEND>\n<RECEIVE>\n<ELEMENTS>\n{recv}\n</ELEMENTS>\n</RECEIVE>\n</ROOT>\n"
    )
}

const CFG: &str = "<IP_NUMBER>10.0.0.2</IP_NUMBER>\n<PORT>6008</PORT>\n<SENTYPE>ImFree</SENTYPE>";
const SEND: &str = "<ELEMENT TAG=\"DEF_RIst\" TYPE=\"DOUBLE\" INDX=\"INTERNAL\" HOLDON=\"1\"/>";
const RECV: &str = "<ELEMENT TAG=\"RKorr.X\" TYPE=\"DOUBLE\" INDX=\"1\" HOLDON=\"1\"/>";

fn err(text: &str) -> String {
    RsiConfig::parse(text, "cell.xml").unwrap_err().to_string()
}

/// Assert the message names the file, the line and every given fragment.
fn assert_names(msg: &str, line: usize, parts: &[&str]) {
    assert!(msg.starts_with(&format!("cell.xml:{line}:")), "{msg}");
    for p in parts {
        assert!(msg.contains(p), "{msg} lacks {p}");
    }
}

#[test]
fn tolerant_of_order_case_comments_declaration() {
    let text = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<!-- c -->\n<ROOT>\n <CONFIG><!-- x -->\n\
        <SENTYPE> Foo </SENTYPE>\n<port>6008</port>\n<IP_NUMBER>\t10.0.0.2\n</IP_NUMBER>\n\
        <ONLYSEND>true</ONLYSEND></CONFIG>\n<SEND><ELEMENTS>\n\
        <ELEMENT  HOLDON = '0' INDX=\"internal\" TYPE=\"float\" TAG=\"DEF_RIst\" />\n\
        <ELEMENT TAG=\"Digout.o1\" TYPE=\"BOOL\" INDX=\"64\"/>\n\
        <ELEMENT TAG=\"DiL\" TYPE=\"LONG\" INDX=\"2\" HOLDON=\"0\"></ELEMENT>\n\
        <ELEMENT TAG=\"Digout.o2\" TYPE=\"BOOL\" INDX=\"3\"/>\n\
        </ELEMENTS></SEND></ROOT>";
    let c = RsiConfig::parse(text, "t.xml").unwrap();
    assert_eq!(c.sentype, "Foo");
    assert!(c.only_send);
    assert!(c.receive.is_empty());
    assert_eq!(c.send[0].value_type, ValueType::Double);
    assert_eq!(c.send[0].line, 11);
    assert_eq!(c.send[1].index, Index::Channel(64));
    let l = c.send_layout();
    let order: Vec<_> = l.fields().map(|f| (f.element, f.attr)).skip(6).collect();
    assert_eq!(
        order,
        vec![
            ("Digout", Some("o1")),
            ("Digout", Some("o2")),
            ("DiL", None)
        ]
    );
}

#[test]
fn missing_required_config() {
    let m = err(&doc("<PORT>1</PORT><SENTYPE>x</SENTYPE>", SEND, RECV));
    assert_names(&m, 2, &["IP_NUMBER"]);
    let m = err(&doc(
        "<IP_NUMBER>1.2.3.4</IP_NUMBER><SENTYPE>x</SENTYPE>",
        SEND,
        RECV,
    ));
    assert_names(&m, 2, &["PORT"]);
    let m = err(&doc(
        "<IP_NUMBER>1.2.3.4</IP_NUMBER><PORT>1</PORT><SENTYPE></SENTYPE>",
        SEND,
        RECV,
    ));
    assert_names(&m, 2, &["SENTYPE"]);
}

#[test]
fn bad_config_values() {
    let m = err(&doc(
        "<IP_NUMBER>10.0.0.2</IP_NUMBER>\n<PORT>0</PORT>\n<SENTYPE>x</SENTYPE>",
        SEND,
        RECV,
    ));
    assert_names(&m, 4, &["PORT", "\"0\""]);
    let m = err(&doc(
        "<IP_NUMBER>10.0.0.2</IP_NUMBER>\n<PORT>70000</PORT>\n<SENTYPE>x</SENTYPE>",
        SEND,
        RECV,
    ));
    assert_names(&m, 4, &["PORT", "70000"]);
    let m = err(&doc(
        "<IP_NUMBER>::1</IP_NUMBER>\n<PORT>1</PORT>\n<SENTYPE>x</SENTYPE>",
        SEND,
        RECV,
    ));
    assert_names(&m, 3, &["IP_NUMBER", "::1"]);
    let m = err(&doc(
        "<IP_NUMBER>10.0.0.256</IP_NUMBER>\n<PORT>1</PORT>\n<SENTYPE>x</SENTYPE>",
        SEND,
        RECV,
    ));
    assert_names(&m, 3, &["IP_NUMBER", "10.0.0.256"]);
    let m = err(&doc(
        &format!("{CFG}\n<PROTOCOL>SCTP</PROTOCOL>"),
        SEND,
        RECV,
    ));
    assert_names(&m, 6, &["PROTOCOL", "SCTP"]);
    let m = err(&doc(
        &format!("{CFG}\n<ONLYSEND>maybe</ONLYSEND>"),
        SEND,
        RECV,
    ));
    assert_names(&m, 6, &["ONLYSEND", "maybe"]);
    let m = err(&doc(
        &format!("{CFG}\n<PROTCOLLENGTH>x</PROTCOLLENGTH>"),
        SEND,
        RECV,
    ));
    assert_names(&m, 6, &["PROTCOLLENGTH"]);
    let m = err(&doc(&format!("{CFG}\n<PORT>7</PORT>"), SEND, RECV));
    assert_names(&m, 6, &["PORT", "twice", "line 4"]);
}

#[test]
fn tcp_declared() {
    let c = RsiConfig::parse(
        &doc(
            &format!("{CFG}<PROTOCOL>tcp</PROTOCOL><PROTCOLLENGTH>On</PROTCOLLENGTH>"),
            SEND,
            RECV,
        ),
        "x",
    )
    .unwrap();
    assert_eq!(c.protocol, Protocol::Tcp);
    assert!(c.protocol_length);
}

/// Line of the first SEND element in `doc` output with the default CONFIG.
const SEND_LINE: usize = 9;
const RECV_LINE: usize = 14;

#[test]
fn bad_element_attributes() {
    let cases = [
        (
            "<ELEMENT TAG=\"A.x\" TYPE=\"INT\" INDX=\"1\"/>",
            &["TYPE", "INT", "A.x"][..],
        ),
        (
            "<ELEMENT TAG=\"A.x\" TYPE=\"LONG\" INDX=\"0\"/>",
            &["INDX", "\"0\""][..],
        ),
        (
            "<ELEMENT TAG=\"A.x\" TYPE=\"LONG\" INDX=\"65\"/>",
            &["INDX", "65"][..],
        ),
        (
            "<ELEMENT TAG=\"A.x\" TYPE=\"LONG\" INDX=\"EXTERNAL\"/>",
            &["INDX", "EXTERNAL"][..],
        ),
        (
            "<ELEMENT TAG=\"A.x\" TYPE=\"LONG\" INDX=\"1\" HOLDON=\"2\"/>",
            &["HOLDON", "\"2\""][..],
        ),
        (
            "<ELEMENT TAG=\"A.x\" TYPE=\"LONG\" INDX=\"1\" UNIT=\"m\"/>",
            &["UNIT", "\"m\""][..],
        ),
        (
            "<ELEMENT TAG=\"A.x\" INDX=\"1\"/>",
            &["lacks", "TYPE", "A.x"][..],
        ),
        (
            "<ELEMENT TAG=\"A.x\" TYPE=\"LONG\"/>",
            &["lacks", "INDX"][..],
        ),
        ("<ELEMENT TYPE=\"LONG\" INDX=\"1\"/>", &["lacks", "TAG"][..]),
    ];
    for (elem, parts) in cases {
        let m = err(&doc(CFG, SEND, elem));
        assert_names(&m, RECV_LINE, parts);
    }
}

#[test]
fn unknown_def_tag() {
    let m = err(&doc(
        CFG,
        "<ELEMENT TAG=\"DEF_RIstX\" TYPE=\"DOUBLE\" INDX=\"INTERNAL\"/>",
        RECV,
    ));
    assert_names(&m, SEND_LINE, &["DEF_RIstX", "unknown predefined"]);
}

#[test]
fn bad_user_tags() {
    for tag in ["a.b.c", "9x", "RKorr.", "IPOC", "R Korr"] {
        let e = format!("<ELEMENT TAG=\"{tag}\" TYPE=\"DOUBLE\" INDX=\"1\"/>");
        let m = err(&doc(CFG, SEND, &e));
        assert_names(&m, RECV_LINE, &[tag, "invalid tag"]);
    }
}

#[test]
fn duplicate_wire_field() {
    let recv = format!("{RECV}\n<ELEMENT TAG=\"RKorr.X\" TYPE=\"DOUBLE\" INDX=\"2\"/>");
    let m = err(&doc(CFG, SEND, &recv));
    assert_names(
        &m,
        RECV_LINE + 1,
        &["RECEIVE", "RKorr.X", "already declared at line 14"],
    );
    // a DEF_ expansion colliding with a user tag
    let send = format!("<ELEMENT TAG=\"RIst.Y\" TYPE=\"DOUBLE\" INDX=\"1\"/>\n{SEND}");
    let m = err(&doc(CFG, &send, RECV));
    assert_names(&m, SEND_LINE + 1, &["SEND", "DEF_RIst", "RIst.Y", "line 9"]);
}

#[test]
fn text_and_attributes() {
    let recv = format!("{RECV}\n<ELEMENT TAG=\"RKorr\" TYPE=\"DOUBLE\" INDX=\"2\"/>");
    let m = err(&doc(CFG, SEND, &recv));
    assert_names(
        &m,
        RECV_LINE + 1,
        &["RKorr", "both as a text element and with attributes"],
    );
}

#[test]
fn malformed_xml() {
    let m = err("<ROOT>\n<CONFIG>\n<PORT>1</CONFIG>\n</ROOT>");
    assert_names(&m, 3, &["malformed XML"]);
    let m = err("<ROOT>\n<CONFIG>\n");
    assert!(m.starts_with("cell.xml:"), "{m}");
    let m =
        err("<ROOT>\n<SEND><ELEMENTS>\n<ELEMENT TAG=\"a\" TAG=\"b\" TYPE=\"LONG\" INDX=\"1\"/>");
    assert_names(&m, 3, &["ELEMENT"]);
    let m = err("");
    assert!(m.starts_with("cell.xml:"), "{m}");
}

#[test]
fn wrong_root_and_misplaced_element() {
    let m = err("\n<CONFIGURATION/>");
    assert_names(&m, 2, &["CONFIGURATION", "ROOT"]);
    let m = err("<ROOT>\n<SEND>\n<ELEMENT TAG=\"a\" TYPE=\"LONG\" INDX=\"1\"/></SEND></ROOT>");
    assert_names(&m, 3, &["ELEMENT", "SEND"]);
}

// ---- issue 7 finding 7 and issue 11 part 5: complete, unique, plain, strict ----

/// The text of `KRC2_UDP` cut right before `needle`.
fn cut_before(needle: &str) -> &'static str {
    let at = KRC2_UDP.find(needle).unwrap();
    &KRC2_UDP[..at]
}

#[test]
fn a_file_truncated_before_its_closing_tags_is_refused() {
    // Today's failure: cut after the EStr line, the file parsed and silently
    // had no RECEIVE `Stop`.
    let text = cut_before("      <!-- <Stop>0|1</Stop>");
    let e = RsiConfig::parse(text, "cell.xml").unwrap_err();
    let m = e.to_string();
    let elements_line = 1 + KRC2_UDP[..KRC2_UDP.rfind("<ELEMENTS>").unwrap()]
        .matches('\n')
        .count();
    assert_names(
        &m,
        elements_line,
        &["<ELEMENTS>", "never closed", "truncated"],
    );
    assert!(m.contains("3 element(s) open"), "{m}");
}

#[test]
fn every_truncation_of_a_shipped_file_is_refused() {
    let end = KRC2_UDP.trim_end().len();
    for cut in 0..end {
        if !KRC2_UDP.is_char_boundary(cut) {
            continue;
        }
        let text = &KRC2_UDP[..cut];
        assert!(
            RsiConfig::parse(text, "cell.xml").is_err(),
            "accepted when cut at byte {cut}: ...{:?}",
            &text[cut.saturating_sub(40)..]
        );
    }
    assert!(RsiConfig::parse(&KRC2_UDP[..end], "cell.xml").is_ok());
}

#[test]
fn two_elements_on_one_channel_are_refused() {
    let recv = format!("{RECV}\n<ELEMENT TAG=\"Stop\" TYPE=\"BOOL\" INDX=\"1\" HOLDON=\"0\"/>");
    let m = err(&doc(CFG, SEND, &recv));
    assert_names(
        &m,
        RECV_LINE + 1,
        &[
            "RECEIVE",
            "TAG=\"Stop\"",
            "INDX=\"1\"",
            "TAG=\"RKorr.X\"",
            "line 14",
        ],
    );
    let send = format!(
        "{SEND}\n<ELEMENT TAG=\"A\" TYPE=\"LONG\" INDX=\"3\"/>\n<ELEMENT TAG=\"B\" TYPE=\"LONG\" INDX=\"3\"/>"
    );
    let m = err(&doc(CFG, &send, RECV));
    assert_names(&m, SEND_LINE + 2, &["SEND", "TAG=\"B\"", "INDX=\"3\""]);
    // SEND INDX 1 is an input, RECEIVE INDX 1 an output: no clash.
    let send = format!("{SEND}\n<ELEMENT TAG=\"A\" TYPE=\"LONG\" INDX=\"1\"/>");
    assert!(RsiConfig::parse(&doc(CFG, &send, RECV), "x").is_ok());
    // INTERNAL is not a channel.
    let recv = format!("{RECV}\n<ELEMENT TAG=\"DEF_EStr\" TYPE=\"STRING\" INDX=\"INTERNAL\"/>");
    let send2 = format!("{SEND}\n<ELEMENT TAG=\"DEF_Delay\" TYPE=\"LONG\" INDX=\"INTERNAL\"/>");
    assert!(RsiConfig::parse(&doc(CFG, &send2, &recv), "x").is_ok());
}

#[test]
fn sentype_must_be_a_plain_name() {
    for (written, shown) in [
        ("Im&amp;Free", "Im&Free"),
        ("a&lt;b&gt;", "a<b>"),
        ("Im Free", "Im Free"),
        ("Im\u{1}Free", "Im\\u{1}Free"),
        ("Im\"Free", "Im\\\"Free"),
        ("Imfrée", "Imfrée"),
    ] {
        let cfg = format!(
            "<IP_NUMBER>10.0.0.2</IP_NUMBER>\n<PORT>6008</PORT>\n<SENTYPE>{written}</SENTYPE>"
        );
        let m = err(&doc(&cfg, SEND, RECV));
        assert_names(&m, 5, &["<SENTYPE>", shown, "plain name"]);
        assert!(!m.chars().any(|c| c.is_control()), "{m:?}");
    }
    for ok in ["ImFree", "KROSHU", "Kuka_Rsi_2"] {
        let cfg =
            format!("<IP_NUMBER>10.0.0.2</IP_NUMBER><PORT>6008</PORT><SENTYPE>{ok}</SENTYPE>");
        assert_eq!(
            RsiConfig::parse(&doc(&cfg, SEND, RECV), "x")
                .unwrap()
                .sentype,
            ok
        );
    }
}

#[test]
fn every_refusal_names_file_line_and_element() {
    let cases: Vec<(String, usize, &str)> = vec![
        (
            doc(CFG, SEND, RECV).replace("</RECEIVE>\n</ROOT>\n", ""),
            12,
            "<RECEIVE>",
        ),
        (
            "<ROOT>\n<CONFIG>\n<PORT>1</CONFIG>\n</ROOT>".into(),
            3,
            "<PORT>",
        ),
        (
            "<ROOT>\n<CONFIG>\n<PORT>1</PORT>&bogus;</CONFIG></ROOT>".into(),
            3,
            "<CONFIG>",
        ),
        ("<ROOT/>\n<ROOT/>".into(), 2, "<document>"),
        (
            doc(
                CFG,
                SEND,
                "<ELEMENT TAG=\"A\" TYPE=\"LONG\" INDX=\"1\" INDX=\"2\"/>",
            ),
            RECV_LINE,
            "<ELEMENT",
        ),
        (
            doc(
                CFG,
                SEND,
                "<ELEMENT TAG=\"A\" TYPE=\"LONG\" INDX=\"1&x;\"/>",
            ),
            RECV_LINE,
            "<ELEMENT",
        ),
    ];
    for (text, line, element) in cases {
        let m = err(&text);
        assert_names(&m, line, &[element]);
    }
}

#[test]
fn shipped_files_have_no_strict_parser_warnings() {
    for (name, text) in [
        ("krc2 udp", KRC2_UDP),
        ("krc2 tcp", KRC2_TCP),
        ("krc4", KRC4),
    ] {
        let c = RsiConfig::parse(text, name).unwrap();
        assert!(c.warnings.is_empty(), "{name}: {:?}", c.warnings);
    }
}

#[test]
fn input_a_strict_parser_rejects_is_accepted_with_a_warning() {
    let text = doc(
        &format!("{CFG}\n<!-- serve --rsi-config -->\n<!-- ends badly --->"),
        SEND,
        RECV,
    );
    let text = format!(
        "\n<?xml version=\"1.0\"?>\n{}\njunk after the root\u{7}<!-- x -->\n<?pi?>",
        text.replace(
            "<ELEMENT TAG=\"RKorr.X\"",
            "<ELEMENT NOTE=\"a<b\" TAG=\"RKorr.X\""
        )
        .replace("<PORT>", "<PORT unit=1>")
    );
    let c = RsiConfig::parse(&text, "cell.xml").unwrap();
    let shown: Vec<String> = c.warnings.iter().map(|w| w.to_string()).collect();
    let expect = [
        (2, "XML declaration is not at the very start"),
        (8, "\"--\" inside a comment"),
        (6, "malformed attribute in <PORT>"),
        (9, "\"--\" inside a comment"),
        (18, "'<' inside the value of attribute NOTE of <ELEMENT>"),
        (23, "text outside the document element"),
        (23, "U+0007"),
    ];
    for (line, what) in expect {
        assert!(
            shown.iter().any(|w| w.starts_with(&format!(
                "cell.xml:{line}: a strict XML 1.0 parser rejects this: "
            )) && w.contains(what)),
            "no warning {what:?} at line {line}: {shown:#?}"
        );
    }
    assert_eq!(c.warnings.len(), expect.len(), "{shown:#?}");
}

/// XML 1.0 (§2.8, §4.3.3) allows a UTF-8 byte order mark before the
/// declaration, and expat accepts it: no warning. A declaration after
/// anything else (even after the BOM) still gets one.
#[test]
fn a_utf8_bom_before_the_declaration_is_accepted_without_a_warning() {
    for (name, text) in [("krc4", KRC4), ("krc2 udp", KRC2_UDP)] {
        let plain = RsiConfig::parse(text, name).unwrap();
        let bom = RsiConfig::parse(&format!("\u{FEFF}{text}"), name).unwrap();
        assert!(bom.warnings.is_empty(), "{name}: {:?}", bom.warnings);
        assert_eq!(bom.ip, plain.ip);
        assert_eq!(bom.port, plain.port);
        assert_eq!(bom.sentype, plain.sentype);
        let late = RsiConfig::parse(&format!("\u{FEFF}\n{text}"), name).unwrap();
        let shown: Vec<String> = late.warnings.iter().map(|w| w.to_string()).collect();
        assert!(
            shown.len() == 1 && shown[0].contains("not at the very start"),
            "{name}: {shown:?}"
        );
    }
}
