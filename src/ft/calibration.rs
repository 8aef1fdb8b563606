//! The ways an ATI Net F/T tells its clients how to scale RDT counts, sans-IO: the
//! TCP interface on port 49151 (READCALINFO, also READFT) and the HTTP pages
//! `netftapi2.xml` (`cfgcpf`, `cfgcpt`, `scfgfu`, `scfgtu`, root `<netft>`) and
//! `netftcalapi.xml` (`calcpf`, `calcpt`, root `<netftCalibration>`).
//!
//! Layouts (reference notes §1.4, §1.7; Net F/T manual §11): every TCP command is
//! 20 bytes, its first byte the command (READFT 0, READCALINFO 1, WRITETRANSFORM 2,
//! WRITETHRESHOLD 3); every response starts with 0x12 0x34. READCALINFO's response is
//! header, u8 force units, u8 torque units, u32 counts per force, u32 counts per
//! torque, u16 scale factors × 6 (24 bytes, big-endian); READFT's is header, the
//! upper 16 bits of the status word and six 16-bit counts (16 bytes), where a force
//! is `count16 × scale_factor / counts_per_force`. Unit codes: force 1 lbf, 2 N,
//! 3 klbf, 4 kN, 5 kgf, 6 gf; torque 1 lbf·in, 2 lbf·ft, 3 N·m, 4 N·mm, 5 kgf·cm,
//! 6 kN·m. Counts per unit are converted to counts per N and N·m here, so a device
//! configured in other units still scales right.

use std::fmt::Write as _;

use quick_xml::Reader;
use quick_xml::events::Event;

use crate::ft::rdt::Calibration;

/// The device's TCP port for these commands.
pub const TCP_PORT: u16 = 49151;
/// Length of every TCP command.
pub const COMMAND_LEN: usize = 20;
/// Length of the READCALINFO response.
pub const CAL_INFO_LEN: usize = 24;
/// Length of the READFT response.
pub const READ_FT_LEN: usize = 16;
/// The first two bytes of every response.
pub const RESPONSE_HEADER: [u8; 2] = [0x12, 0x34];

/// A TCP command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TcpCommand {
    /// READFT (0): one 16-bit sample.
    ReadFt {
        /// Monitor-condition enable bitmap.
        mc_enable: u16,
        /// Bit 0 bias, bit 1 clear the monitor-condition latch.
        sys_commands: u16,
    },
    /// READCALINFO (1).
    ReadCalInfo,
    /// WRITETRANSFORM (2) or WRITETHRESHOLD (3): the command byte.
    Write(u8),
    /// Anything else: the command byte.
    Unknown(u8),
}

impl TcpCommand {
    /// Decodes a 20-byte command.
    pub fn decode(bytes: &[u8; COMMAND_LEN]) -> TcpCommand {
        match bytes[0] {
            0 => TcpCommand::ReadFt {
                mc_enable: u16::from_be_bytes([bytes[16], bytes[17]]),
                sys_commands: u16::from_be_bytes([bytes[18], bytes[19]]),
            },
            1 => TcpCommand::ReadCalInfo,
            c @ (2 | 3) => TcpCommand::Write(c),
            c => TcpCommand::Unknown(c),
        }
    }

    /// The READCALINFO command.
    pub fn read_cal_info() -> [u8; COMMAND_LEN] {
        let mut b = [0u8; COMMAND_LEN];
        b[0] = 1;
        b
    }
}

/// Why a calibration could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// A response of the wrong length or header.
    #[error("READCALINFO response: {0}")]
    BadResponse(&'static str),
    /// A unit code or name the conversion does not know.
    #[error("unknown {what} unit {unit:?}")]
    UnknownUnit {
        /// `force` or `torque`.
        what: &'static str,
        /// The code or name.
        unit: String,
    },
    /// The XML page is not what the device serves.
    #[error("{page}: {why}")]
    BadPage {
        /// `netftapi2.xml` or `netftcalapi.xml`.
        page: &'static str,
        /// What is wrong.
        why: String,
    },
    /// The counts per unit are not positive.
    #[error("counts per unit: {0}")]
    Scaling(#[from] crate::ft::rdt::RdtError),
}

/// Newtons per force unit, by TCP code.
fn force_unit_n(code: u8) -> Option<f64> {
    Some(match code {
        1 => 4.448_221_615_260_5,
        2 => 1.0,
        3 => 4_448.221_615_260_5,
        4 => 1_000.0,
        5 => 9.806_65,
        6 => 0.009_806_65,
        _ => return None,
    })
}

/// Newton-metres per torque unit, by TCP code.
fn torque_unit_nm(code: u8) -> Option<f64> {
    Some(match code {
        1 => 0.112_984_829_027_616_7,
        2 => 1.355_817_948_331_400_4,
        3 => 1.0,
        4 => 0.001,
        5 => 0.098_066_5,
        6 => 1_000.0,
        _ => return None,
    })
}

/// The TCP code of a force unit as the web pages write it (`N`, `lbf`, …).
fn force_code(name: &str) -> Option<u8> {
    Some(match name.trim() {
        "lbf" => 1,
        "N" => 2,
        "klbf" => 3,
        "kN" => 4,
        "kgf" | "kg" => 5,
        "gf" | "g" => 6,
        _ => return None,
    })
}

/// The TCP code of a torque unit as the web pages write it (`Nm`, `lbf-in`, …).
fn torque_code(name: &str) -> Option<u8> {
    Some(match name.trim() {
        "lbf-in" | "lbfin" | "in-lb" => 1,
        "lbf-ft" | "lbfft" | "ft-lb" => 2,
        "Nm" | "N-m" | "N·m" => 3,
        "Nmm" | "N-mm" => 4,
        "kgf-cm" | "kg-cm" => 5,
        "kNm" | "kN-m" => 6,
        _ => return None,
    })
}

/// The calibration of the device, as READCALINFO reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CalInfo {
    /// Force unit code (2 = N).
    pub force_units: u8,
    /// Torque unit code (3 = N·m).
    pub torque_units: u8,
    /// Counts per force unit.
    pub counts_per_force: u32,
    /// Counts per torque unit.
    pub counts_per_torque: u32,
    /// Extra scaling of READFT's 16-bit counts, Fx..Tz.
    pub scale_factors: [u16; 6],
}

impl CalInfo {
    /// The device's calibration for an RDT scaling in N and N·m: counts rounded to
    /// whole counts (the device reports integers), 16-bit scale factors that fit
    /// ±1000 N and ±100 N·m into READFT's counts.
    pub fn of(c: &Calibration) -> CalInfo {
        let counts = |v: f64| v.round().clamp(1.0, f64::from(u32::MAX)) as u32;
        let scale = |cpu: f64, range: f64| {
            (cpu * range / f64::from(i16::MAX))
                .ceil()
                .clamp(1.0, f64::from(u16::MAX)) as u16
        };
        let (sf, st) = (
            scale(c.counts_per_force, 1000.0),
            scale(c.counts_per_torque, 100.0),
        );
        CalInfo {
            force_units: 2,
            torque_units: 3,
            counts_per_force: counts(c.counts_per_force),
            counts_per_torque: counts(c.counts_per_torque),
            scale_factors: [sf, sf, sf, st, st, st],
        }
    }

    /// The 24-byte response.
    pub fn encode(&self) -> [u8; CAL_INFO_LEN] {
        let mut b = [0u8; CAL_INFO_LEN];
        b[..2].copy_from_slice(&RESPONSE_HEADER);
        b[2] = self.force_units;
        b[3] = self.torque_units;
        b[4..8].copy_from_slice(&self.counts_per_force.to_be_bytes());
        b[8..12].copy_from_slice(&self.counts_per_torque.to_be_bytes());
        for (i, s) in self.scale_factors.iter().enumerate() {
            b[12 + 2 * i..14 + 2 * i].copy_from_slice(&s.to_be_bytes());
        }
        b
    }

    /// Decodes a READCALINFO response.
    pub fn decode(bytes: &[u8]) -> Result<CalInfo, CalibrationError> {
        let b: &[u8; CAL_INFO_LEN] = bytes
            .try_into()
            .map_err(|_| CalibrationError::BadResponse("not 24 bytes"))?;
        if b[..2] != RESPONSE_HEADER {
            return Err(CalibrationError::BadResponse("header is not 0x1234"));
        }
        let u32_at = |i: usize| u32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        Ok(CalInfo {
            force_units: b[2],
            torque_units: b[3],
            counts_per_force: u32_at(4),
            counts_per_torque: u32_at(8),
            scale_factors: std::array::from_fn(|i| {
                u16::from_be_bytes([b[12 + 2 * i], b[13 + 2 * i]])
            }),
        })
    }

    /// Counts per N and per N·m.
    pub fn calibration(&self) -> Result<Calibration, CalibrationError> {
        let f = force_unit_n(self.force_units).ok_or(CalibrationError::UnknownUnit {
            what: "force",
            unit: self.force_units.to_string(),
        })?;
        let t = torque_unit_nm(self.torque_units).ok_or(CalibrationError::UnknownUnit {
            what: "torque",
            unit: self.torque_units.to_string(),
        })?;
        Ok(Calibration::new(
            f64::from(self.counts_per_force) / f,
            f64::from(self.counts_per_torque) / t,
        )?)
    }

    /// READFT's response for a wrench (N, N·m) and status word.
    pub(crate) fn read_ft(&self, wrench: [f64; 6], status: u32) -> [u8; READ_FT_LEN] {
        let mut b = [0u8; READ_FT_LEN];
        b[..2].copy_from_slice(&RESPONSE_HEADER);
        b[2..4].copy_from_slice(&((status >> 16) as u16).to_be_bytes());
        for (i, v) in wrench.iter().enumerate() {
            let per_unit = if i < 3 {
                f64::from(self.counts_per_force)
            } else {
                f64::from(self.counts_per_torque)
            };
            let scale = f64::from(self.scale_factors[i].max(1));
            let c = (v * per_unit / scale)
                .round()
                .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
            b[4 + 2 * i..6 + 2 * i].copy_from_slice(&c.to_be_bytes());
        }
        b
    }
}

/// The response to WRITETRANSFORM / WRITETHRESHOLD: header, the command, a status
/// byte (0 = accepted).
pub(crate) fn write_response(command: u8, status: u8) -> [u8; 4] {
    [RESPONSE_HEADER[0], RESPONSE_HEADER[1], command, status]
}

/// What the device's web pages say about the active configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct Pages {
    /// `prodname`.
    pub product: String,
    /// Calibration serial number (`calsn`).
    pub serial: String,
    /// Active configuration / calibration index (`setcfgsel`, `cfgcalsel`).
    pub index: u32,
    /// Counts per N.
    pub counts_per_force: f64,
    /// Counts per N·m.
    pub counts_per_torque: f64,
    /// RDT output rate, Hz (`comrdtrate`).
    pub rdt_rate_hz: u32,
    /// Internal sample rate, Hz (`runrate`).
    pub internal_rate_hz: u32,
}

fn number(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v}")
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Pages {
    /// `netftapi2.xml`: the active configuration (units N and Nm).
    pub fn netftapi2(&self) -> String {
        let mut x = String::from("<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<netft>\n");
        let _ = writeln!(x, "<prodname>{}</prodname>", escape(&self.product));
        let _ = writeln!(x, "<setcfgsel>{}</setcfgsel>", self.index);
        let _ = writeln!(x, "<cfgnam>forcegate emulator</cfgnam>");
        let _ = writeln!(x, "<cfgcalsel>{}</cfgcalsel>", self.index);
        let _ = writeln!(x, "<cfgcpf>{}</cfgcpf>", number(self.counts_per_force));
        let _ = writeln!(x, "<cfgcpt>{}</cfgcpt>", number(self.counts_per_torque));
        let _ = writeln!(x, "<scfgfu>N</scfgfu>");
        let _ = writeln!(x, "<scfgtu>Nm</scfgtu>");
        let _ = writeln!(x, "<comrdtrate>{}</comrdtrate>", self.rdt_rate_hz);
        let _ = writeln!(x, "<runrate>{}</runrate>", self.internal_rate_hz);
        x.push_str("</netft>\n");
        x
    }

    /// `netftcalapi.xml`: the calibration at `index`.
    pub fn netftcalapi(&self) -> String {
        let mut x =
            String::from("<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<netftCalibration>\n");
        let _ = writeln!(x, "<calsn>{}</calsn>", escape(&self.serial));
        let _ = writeln!(x, "<calindex>{}</calindex>", self.index);
        let _ = writeln!(x, "<calfu>N</calfu>");
        let _ = writeln!(x, "<caltu>Nm</caltu>");
        let _ = writeln!(x, "<calcpf>{}</calcpf>", number(self.counts_per_force));
        let _ = writeln!(x, "<calcpt>{}</calcpt>", number(self.counts_per_torque));
        x.push_str("</netftCalibration>\n");
        x
    }
}

/// The text of the direct children of the root, in order, if the root is `<expected>`.
/// Bounded: at most 256 elements of at most 128 bytes of text each.
fn children(
    page: &'static str,
    xml: &str,
    expected: &str,
) -> Result<Vec<(String, String)>, CalibrationError> {
    let bad = |why: String| CalibrationError::BadPage { page, why };
    let mut r = Reader::from_str(xml);
    let mut root = None;
    let mut out = Vec::new();
    let mut depth = 0usize;
    let mut current: Option<(String, String)> = None;
    loop {
        match r.read_event().map_err(|e| bad(e.to_string()))? {
            Event::Start(e) => {
                let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
                depth += 1;
                if depth == 1 {
                    root = Some(name);
                } else if depth == 2 {
                    current = Some((name, String::new()));
                }
            }
            Event::End(_) => {
                if depth == 2 {
                    if let Some((name, text)) = current.take() {
                        if out.len() >= 256 {
                            return Err(bad("implausibly large".into()));
                        }
                        out.push((name, text.trim().to_string()));
                    }
                }
                depth = depth.saturating_sub(1);
            }
            Event::Text(t) if depth == 2 => {
                let text = t.xml_content().map_err(|e| bad(e.to_string()))?;
                if let Some((_, acc)) = current.as_mut() {
                    if acc.len() + text.len() > 128 {
                        return Err(bad("implausibly large".into()));
                    }
                    acc.push_str(&text);
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    let root = root.ok_or_else(|| bad("empty".into()))?;
    if root != expected {
        return Err(bad(format!("root <{root}>, expected <{expected}>")));
    }
    Ok(out)
}

fn tag<'a>(
    page: &'static str,
    tags: &'a [(String, String)],
    name: &str,
) -> Result<&'a str, CalibrationError> {
    let mut found = tags.iter().filter(|(n, _)| n == name);
    match (found.next(), found.next()) {
        (Some((_, v)), None) => Ok(v),
        (None, _) => Err(CalibrationError::BadPage {
            page,
            why: format!("no <{name}>"),
        }),
        (Some(_), Some(_)) => Err(CalibrationError::BadPage {
            page,
            why: format!("<{name}> more than once"),
        }),
    }
}

fn counts(page: &'static str, name: &str, v: &str) -> Result<f64, CalibrationError> {
    v.parse::<f64>()
        .ok()
        .filter(|x| x.is_finite() && *x > 0.0)
        .ok_or_else(|| CalibrationError::BadPage {
            page,
            why: format!("<{name}> = {v:?} is not a positive number"),
        })
}

fn scaled(
    cpf: f64,
    cpt: f64,
    force_unit: &str,
    torque_unit: &str,
) -> Result<Calibration, CalibrationError> {
    let f = force_code(force_unit)
        .and_then(force_unit_n)
        .ok_or_else(|| CalibrationError::UnknownUnit {
            what: "force",
            unit: force_unit.to_string(),
        })?;
    let t = torque_code(torque_unit)
        .and_then(torque_unit_nm)
        .ok_or_else(|| CalibrationError::UnknownUnit {
            what: "torque",
            unit: torque_unit.to_string(),
        })?;
    Ok(Calibration::new(cpf / f, cpt / t)?)
}

/// Counts per N and N·m from `netftapi2.xml` (`cfgcpf`, `cfgcpt`, `scfgfu`,
/// `scfgtu`, each exactly once, as netft-cpp requires).
pub(crate) fn parse_netftapi2(xml: &str) -> Result<Calibration, CalibrationError> {
    const PAGE: &str = "netftapi2.xml";
    let tags = children(PAGE, xml, "netft")?;
    let cpf = counts(PAGE, "cfgcpf", tag(PAGE, &tags, "cfgcpf")?)?;
    let cpt = counts(PAGE, "cfgcpt", tag(PAGE, &tags, "cfgcpt")?)?;
    scaled(
        cpf,
        cpt,
        tag(PAGE, &tags, "scfgfu")?,
        tag(PAGE, &tags, "scfgtu")?,
    )
}

/// Counts per N and N·m from `netftcalapi.xml` (`calcpf`, `calcpt`; units `calfu`,
/// `caltu` when present, else N and N·m).
pub(crate) fn parse_netftcalapi(xml: &str) -> Result<Calibration, CalibrationError> {
    const PAGE: &str = "netftcalapi.xml";
    let tags = children(PAGE, xml, "netftCalibration")?;
    let cpf = counts(PAGE, "calcpf", tag(PAGE, &tags, "calcpf")?)?;
    let cpt = counts(PAGE, "calcpt", tag(PAGE, &tags, "calcpt")?)?;
    let fu = tag(PAGE, &tags, "calfu").unwrap_or("N");
    let tu = tag(PAGE, &tags, "caltu").unwrap_or("Nm");
    scaled(cpf, cpt, fu, tu)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn read_cal_info_has_the_manuals_layout() {
        let info = CalInfo::of(&Calibration::new(1_000_000.0, 500_000.0).unwrap());
        let b = info.encode();
        // 0x1234, N (2), N·m (3), 1e6 = 0x000F4240, 5e5 = 0x0007A120, then 6 × u16.
        assert_eq!(
            &b[..12],
            &[
                0x12, 0x34, 2, 3, 0x00, 0x0F, 0x42, 0x40, 0x00, 0x07, 0xA1, 0x20
            ]
        );
        let back = CalInfo::decode(&b).unwrap();
        assert_eq!(back, info);
        let c = back.calibration().unwrap();
        assert_eq!((c.counts_per_force, c.counts_per_torque), (1e6, 5e5));
        assert!(CalInfo::decode(&b[..23]).is_err());
        let mut bad = b;
        bad[0] = 0;
        assert!(CalInfo::decode(&bad).is_err());
        // lbf and lbf·in: counts per lbf → counts per N.
        let lbf = CalInfo {
            force_units: 1,
            torque_units: 1,
            ..info
        };
        let c = lbf.calibration().unwrap();
        assert!((c.counts_per_force - 1e6 / 4.448_221_615_260_5).abs() < 1e-6);
        assert!(
            CalInfo {
                force_units: 9,
                ..info
            }
            .calibration()
            .is_err()
        );
    }

    #[test]
    fn commands_decode_and_read_ft_scales_into_16_bits() {
        assert_eq!(
            TcpCommand::decode(&TcpCommand::read_cal_info()),
            TcpCommand::ReadCalInfo
        );
        let mut readft = [0u8; COMMAND_LEN];
        readft[19] = 1;
        assert_eq!(
            TcpCommand::decode(&readft),
            TcpCommand::ReadFt {
                mc_enable: 0,
                sys_commands: 1
            }
        );
        let info = CalInfo::of(&Calibration::default());
        let r = info.read_ft([10.0, 0.0, -500.0, 1.0, 0.0, 0.0], 0x8001_0000);
        assert_eq!(&r[..4], &[0x12, 0x34, 0x80, 0x01]);
        let fx = i16::from_be_bytes([r[4], r[5]]);
        let back = f64::from(fx) * f64::from(info.scale_factors[0]) / 1e6;
        assert!((back - 10.0).abs() < 0.05, "{back}");
        assert_eq!(write_response(2, 1), [0x12, 0x34, 2, 1]);
    }

    #[test]
    fn pages_round_trip_and_garbage_is_refused() {
        let p = Pages {
            product: "forcegate <emulator>".into(),
            serial: "FT-EMU".into(),
            index: 0,
            counts_per_force: 2_000_000.0,
            counts_per_torque: 250_000.5,
            rdt_rate_hz: 1000,
            internal_rate_hz: 7000,
        };
        let c = parse_netftapi2(&p.netftapi2()).unwrap();
        assert_eq!((c.counts_per_force, c.counts_per_torque), (2e6, 250_000.5));
        assert!(p.netftapi2().contains("<cfgcpf>2000000</cfgcpf>"));
        let c = parse_netftcalapi(&p.netftcalapi()).unwrap();
        assert_eq!(c.counts_per_force, 2e6);
        for garbage in [
            "",
            "not xml",
            "<netft><cfgcpf>1</cfgcpf></netft>",
            "<netft><cfgcpf>-1</cfgcpf><cfgcpt>1</cfgcpt><scfgfu>N</scfgfu><scfgtu>Nm</scfgtu></netft>",
            "<netft><cfgcpf>1</cfgcpf><cfgcpf>2</cfgcpf><cfgcpt>1</cfgcpt><scfgfu>N</scfgfu><scfgtu>Nm</scfgtu></netft>",
            "<other><cfgcpf>1</cfgcpf></other>",
            "<netft><cfgcpf>1</cfgcpf><cfgcpt>1</cfgcpt><scfgfu>furlong</scfgfu><scfgtu>Nm</scfgtu></netft>",
        ] {
            assert!(parse_netftapi2(garbage).is_err(), "{garbage:?}");
        }
        let lbf = "<netft><cfgcpf>1000000</cfgcpf><cfgcpt>1000000</cfgcpt><scfgfu>lbf</scfgfu><scfgtu>lbf-in</scfgtu></netft>";
        let c = parse_netftapi2(lbf).unwrap();
        assert!((c.counts_per_force - 1e6 / 4.448_221_615_260_5).abs() < 1e-6);
    }
}
