//! Which source addresses may talk RSI to us. The controller's IP is latched
//! for the session (its port is ephemeral and may change when RSI restarts);
//! everybody else is ignored and counted, so a stray tool on the cell network
//! can never steer the robot.

use std::net::IpAddr;

/// Allow-list, or latch-the-first-valid-sender when empty.
#[derive(Debug, Clone, Default)]
pub struct Peers {
    allow: Vec<IpAddr>,
    latched: Option<IpAddr>,
}

impl Peers {
    /// `allow` empty means: latch the first sender of a valid telegram.
    pub fn new(allow: Vec<IpAddr>) -> Self {
        Self {
            allow,
            latched: None,
        }
    }

    /// Whether a datagram from `ip` is worth parsing at all.
    pub fn admits(&self, ip: IpAddr) -> bool {
        if !self.allow.is_empty() {
            return self.allow.iter().any(|a| same_ip(*a, ip));
        }
        self.latched.is_none_or(|l| same_ip(l, ip))
    }

    /// A valid telegram came from `ip`: latch it if nothing is latched yet.
    pub fn confirm(&mut self, ip: IpAddr) {
        if self.latched.is_none() {
            self.latched = Some(ip);
        }
    }

    /// The controller address, once known.
    pub fn latched(&self) -> Option<IpAddr> {
        self.latched
    }
}

/// IPv4 and IPv4-mapped IPv6 compare equal (dual-stack sockets).
fn same_ip(a: IpAddr, b: IpAddr) -> bool {
    let canon = |ip: IpAddr| match ip {
        IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(ip, IpAddr::V4),
        v4 => v4,
    };
    canon(a) == canon(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latches_first_confirmed_sender() {
        let mut p = Peers::new(vec![]);
        let robot: IpAddr = "127.0.0.1".parse().unwrap();
        let other: IpAddr = "127.0.0.2".parse().unwrap();
        assert!(p.admits(other));
        p.confirm(robot);
        assert!(p.admits(robot));
        assert!(!p.admits(other));
        let mapped: IpAddr = "::ffff:127.0.0.1".parse().unwrap();
        assert!(p.admits(mapped));
    }

    #[test]
    fn allow_list_is_fixed() {
        let robot: IpAddr = "10.0.0.5".parse().unwrap();
        let mut p = Peers::new(vec![robot]);
        let other: IpAddr = "10.0.0.6".parse().unwrap();
        p.confirm(other);
        assert!(!p.admits(other));
        assert!(p.admits(robot));
    }
}
