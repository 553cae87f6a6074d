//! The drone link's UDP sockets, optionally bound to one network interface (SO_BINDTODEVICE):
//! in direct mode every Tello is 192.168.10.1 on a Wi-Fi network of its own, so a host flying two
//! has one adapter per drone, and only the interface — not the address — tells the drones apart.

use std::io;
use std::net::SocketAddr;

pub use crate::MAX_INTERFACE_LEN;

/// A non-blocking UDP socket bound to `addr`, and with `interface` to that network interface
/// only: what it sends leaves through the interface, and it receives only what came in on it.
/// Two sockets may then share one port on different interfaces (two agents' state ports).
///
/// # Errors
/// A bad interface name, one the host lacks (`ENODEV`), no permission to bind to a device
/// (`CAP_NET_RAW`), or the address in use on that interface.
pub fn bind_udp(addr: SocketAddr, interface: Option<&str>) -> io::Result<std::net::UdpSocket> {
    use socket2::{Domain, Protocol, Socket, Type};
    let socket = Socket::new(Domain::for_address(addr), Type::DGRAM, Some(Protocol::UDP))?;
    if let Some(name) = interface {
        if name.is_empty() || name.len() > MAX_INTERFACE_LEN || name.contains(['/', ' ', '\0']) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!(
                    "{name:?} is no network interface name (1 to 15 characters, no / or space)"
                ),
            ));
        }
        socket.bind_device(Some(name.as_bytes())).map_err(|e| {
            let why = match e.raw_os_error() {
                // ENODEV, EPERM
                Some(19) => "this host has no such interface".to_owned(),
                Some(1) => "binding to an interface needs CAP_NET_RAW (root)".to_owned(),
                _ => e.to_string(),
            };
            io::Error::new(e.kind(), format!("cannot bind to interface {name}: {why}"))
        })?;
    }
    socket.bind(&addr.into())?;
    socket.set_nonblocking(true)?;
    Ok(socket.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_socket_on_an_interface_takes_only_what_came_in_on_it() {
        let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
        // Bound to loopback, it hears loopback.
        let Ok(on_lo) = bind_udp(any, Some("lo")) else {
            eprintln!("skipped: binding to an interface needs CAP_NET_RAW");
            return;
        };
        let to = on_lo.local_addr().unwrap();
        let sender = std::net::UdpSocket::bind(any).unwrap();
        sender.send_to(b"ping", to).unwrap();
        on_lo.set_nonblocking(false).unwrap();
        on_lo.set_read_timeout(Some(std::time::Duration::from_secs(2))).unwrap();
        let mut buf = [0u8; 8];
        let (n, _) = on_lo.recv_from(&mut buf).unwrap();
        assert_eq!(&buf[..n], b"ping");
    }

    #[test]
    fn a_bad_or_missing_interface_is_a_clear_error() {
        let any: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let e = bind_udp(any, Some("no/such")).unwrap_err();
        assert!(e.to_string().contains("no network interface name"), "{e}");
        let e = bind_udp(any, Some("advswarm-none0")).unwrap_err();
        assert!(e.to_string().contains("advswarm-none0"), "{e}");
        assert!(bind_udp(any, None).is_ok());
    }
}
