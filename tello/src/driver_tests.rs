//! Tests of [`super`] (driver.rs).

use super::*;
use crate::command::Direction;
use tokio::time::timeout;

const WAIT: Duration = Duration::from_secs(3);

async fn fake() -> (UdpSocket, DriverConfig) {
    let sock = UdpSocket::bind("127.0.0.1:0").await.expect("bind fake");
    let mut cfg = DriverConfig::new(sock.local_addr().expect("addr"));
    cfg.bind = "127.0.0.1:0".parse().expect("addr");
    cfg.reply_timeout = Duration::from_millis(150);
    cfg.manoeuvre_timeout = Duration::from_millis(300);
    cfg.retries = 2;
    cfg.rc_interval = Duration::from_millis(20);
    cfg.keepalive = Duration::ZERO;
    (sock, cfg)
}

/// The next datagram the fake drone gets, as text, and its sender.
async fn recv(sock: &UdpSocket) -> (String, SocketAddr) {
    let mut buf = [0u8; 512];
    let (n, from) =
        timeout(WAIT, sock.recv_from(&mut buf)).await.expect("fake waited").expect("recv");
    (String::from_utf8_lossy(&buf[..n]).into_owned(), from)
}

/// Whether a datagram arrives within `d`.
async fn quiet_for(sock: &UdpSocket, d: Duration) -> bool {
    let mut buf = [0u8; 512];
    timeout(d, sock.recv_from(&mut buf)).await.is_err()
}

async fn answer(sock: &UdpSocket, expect: &str, reply: &[u8]) {
    let (text, from) = recv(sock).await;
    assert_eq!(text, expect);
    sock.send_to(reply, from).await.expect("reply");
}

async fn connected(sock: &UdpSocket, cfg: DriverConfig) -> Tello {
    let (t, ()) = tokio::join!(Tello::connect(cfg), answer(sock, "command", b"ok"));
    t.expect("connects")
}

#[tokio::test]
async fn ok_value_and_refusal() {
    let (sock, cfg) = fake().await;
    let t = connected(&sock, cfg).await;
    let (r, ()) = tokio::join!(t.send(Command::Takeoff), answer(&sock, "takeoff", b"ok\r\n"));
    assert_eq!(r.expect("ok"), Reply::Ok);
    let (r, ()) = tokio::join!(t.query(Query::Battery), answer(&sock, "battery?", b"87\r\n"));
    assert_eq!(r.expect("value"), "87");
    let fwd = Command::Move(Direction::Forward, 50);
    let (r, ()) = tokio::join!(t.send(fwd), answer(&sock, "forward 50", b"error Not joystick"));
    match r {
        Err(TelloError::Refused { reason, command, .. }) => {
            assert_eq!((reason.as_str(), command.as_str()), ("Not joystick", "forward 50"))
        }
        other => panic!("{other:?}"),
    }
    let s = t.stats();
    assert_eq!((s.sent, s.acked, s.refused, s.timeouts), (4, 3, 1, 0));
}

#[tokio::test]
async fn silent_drone_is_not_connected() {
    let (sock, cfg) = fake().await;
    let err = Tello::connect(cfg).await.expect_err("nobody answers");
    assert!(matches!(err, TelloError::NotConnected { .. }), "{err}");
    assert!(
        err.to_string().contains("no reply to \"command\" within 0.15 s (3 attempts)"),
        "{err}"
    );
    for _ in 0..3 {
        assert_eq!(recv(&sock).await.0, "command");
    }
    assert!(quiet_for(&sock, Duration::from_millis(100)).await);
}

#[tokio::test]
async fn timeouts_retry_only_idempotent_commands() {
    let (sock, cfg) = fake().await;
    let t = connected(&sock, cfg).await;
    let err = t.query(Query::Sdk).await.expect_err("no reply");
    assert!(matches!(err, TelloError::Timeout { attempts: 3, .. }), "{err}");
    for _ in 0..3 {
        assert_eq!(recv(&sock).await.0, "sdk?");
    }
    let err = t.send(Command::Move(Direction::Forward, 50)).await.expect_err("no reply");
    assert_eq!(
        err.to_string(),
        format!("tello {}: no reply to \"forward 50\" within 0.3 s", t.drone())
    );
    assert_eq!(recv(&sock).await.0, "forward 50");
    assert!(quiet_for(&sock, Duration::from_millis(200)).await, "a move is never resent");
    let s = t.stats();
    assert_eq!((s.timeouts, s.retries, s.sent), (2, 2, 5));
}

#[tokio::test]
async fn a_late_reply_is_not_taken_for_the_next_command() {
    let (sock, mut cfg) = fake().await;
    cfg.retries = 0;
    let t = connected(&sock, cfg).await;
    let late = async {
        let (text, from) = recv(&sock).await;
        assert_eq!(text, "sdk?");
        // Well after the driver's 150 ms, even on a loaded machine.
        tokio::time::sleep(Duration::from_millis(400)).await;
        sock.send_to(b"SDK 3.0", from).await.expect("late reply");
    };
    let (r, ()) = tokio::join!(t.query(Query::Sdk), late);
    assert!(matches!(r, Err(TelloError::Timeout { .. })), "{r:?}");
    let (r, ()) = tokio::join!(t.query(Query::Battery), answer(&sock, "battery?", b"64"));
    assert_eq!(r.expect("its own reply"), "64");
    assert_eq!(t.stats().late_reply, 1);
}

#[tokio::test]
async fn wrong_source_mismatched_kind_and_garbage_are_ignored() {
    let (sock, cfg) = fake().await;
    let t = connected(&sock, cfg).await;
    let local = t.local_addr().expect("local");
    let other = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let script = async {
        let (text, from) = recv(&sock).await;
        assert_eq!(text, "battery?");
        other.send_to(b"99", local).await.expect("wrong source");
        sock.send_to(b"ok", from).await.expect("wrong kind");
        sock.send_to(b"\xff\xfe", from).await.expect("garbage");
        sock.send_to(&[b'7'; 300], from).await.expect("oversized");
        sock.send_to(b"42", from).await.expect("the reply");
    };
    let (r, ()) = tokio::join!(t.query(Query::Battery), script);
    assert_eq!(r.expect("value"), "42");
    let s = t.stats();
    assert_eq!((s.wrong_source, s.mismatched_reply, s.garbage), (1, 1, 2));
    assert_eq!(s.garbage_reasons.get("not_utf8"), Some(&1));
    assert_eq!(s.garbage_reasons.get("oversized"), Some(&1));
}

#[tokio::test]
async fn invalid_commands_are_not_sent() {
    let (sock, cfg) = fake().await;
    let t = connected(&sock, cfg).await;
    let r = t.send(Command::Move(Direction::Up, 5)).await;
    assert!(matches!(r, Err(TelloError::Invalid(_))), "{r:?}");
    assert!(quiet_for(&sock, Duration::from_millis(100)).await);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_sends_are_serialised() {
    let (sock, cfg) = fake().await;
    let t = connected(&sock, cfg).await;
    let drone = tokio::spawn(async move {
        let mut seen = Vec::new();
        for _ in 0..8 {
            let (text, from) = recv(&sock).await;
            // Nothing else may arrive while this one is unanswered.
            assert!(quiet_for(&sock, Duration::from_millis(30)).await, "two in flight");
            sock.send_to(b"ok", from).await.expect("reply");
            seen.push(text);
        }
        seen
    });
    let task = |base: u8| {
        let t = t.clone();
        tokio::spawn(async move {
            for i in 0..4 {
                t.send(Command::Speed(base + i)).await.expect("ok");
            }
        })
    };
    let (a, b) = (task(10), task(20));
    a.await.expect("task a");
    b.await.expect("task b");
    let mut seen = drone.await.expect("fake");
    seen.sort();
    let want: Vec<String> = (10..14).chain(20..24).map(|v| format!("speed {v}")).collect();
    assert_eq!(seen, want);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn set_rc_never_blocks_and_is_rate_limited() {
    let (sock, cfg) = fake().await;
    let t = connected(&sock, cfg).await;
    let start = Instant::now();
    for i in 0..1000i32 {
        let v = (i % 101) as i8;
        t.set_rc([v, -v, 0, 0]);
    }
    assert!(start.elapsed() < Duration::from_millis(100), "{:?}", start.elapsed());
    let got = during(&sock, Duration::from_millis(300)).await;
    // 20 ms interval over ~300 ms: about 15 datagrams, never 1000.
    assert!((3..=20).contains(&got.len()), "{} rc datagrams", got.len());
    assert_eq!(got.last().map(String::as_str), Some("rc 90 -90 0 0"));
    assert!(t.stats().rc_coalesced >= 900, "{:?}", t.stats());
    t.set_rc([127, -128, 5, 0]);
    tokio::time::sleep(Duration::from_millis(100)).await;
    t.clear_rc();
    let tail = until_quiet(&sock, Duration::from_millis(100)).await;
    assert!(tail.contains(&"rc 100 -100 5 0".to_owned()), "clamped: {tail:?}");
    assert_eq!(tail.last().map(String::as_str), Some("rc 0 0 0 0"), "{tail:?}");
    // Dropping the last handle while an rc is active leaves the drone hovering.
    t.set_rc([0, 30, 0, 0]);
    tokio::time::sleep(Duration::from_millis(50)).await;
    drop(t);
    let tail = until_quiet(&sock, Duration::from_millis(150)).await;
    assert_eq!(tail.last().map(String::as_str), Some("rc 0 0 0 0"), "{tail:?}");
}

/// Datagrams until none came for `d`.
async fn until_quiet(sock: &UdpSocket, d: Duration) -> Vec<String> {
    let mut got = Vec::new();
    let mut buf = [0u8; 512];
    while let Ok(Ok((n, _))) = timeout(d, sock.recv_from(&mut buf)).await {
        got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
    }
    got
}

/// Datagrams received during `d`.
async fn during(sock: &UdpSocket, d: Duration) -> Vec<String> {
    let end = tokio::time::Instant::now() + d;
    let mut got = Vec::new();
    let mut buf = [0u8; 512];
    while let Ok(Ok((n, _))) = tokio::time::timeout_at(end, sock.recv_from(&mut buf)).await {
        got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
    }
    got
}

#[tokio::test]
async fn land_now_is_synchronous_and_its_replies_are_drained() {
    let (sock, cfg) = fake().await;
    let t = connected(&sock, cfg).await;
    t.set_rc([10, 0, 0, 0]);
    let t2 = t.clone();
    std::thread::spawn(move || t2.land_now()).join().expect("no runtime needed");
    let got = until_quiet(&sock, Duration::from_millis(100)).await;
    let lands: Vec<_> = got.iter().filter(|d| *d == "land").collect();
    assert_eq!(lands.len(), URGENT_REPEATS, "{got:?}");
    assert!(!got[got.len() - 1].starts_with("rc"), "rc stopped quietly: {got:?}");
    let me = t.local_addr().expect("local");
    for _ in 0..URGENT_REPEATS {
        sock.send_to(b"ok", me).await.expect("ok to land");
    }
    let (r, ()) = tokio::join!(t.query(Query::Battery), answer(&sock, "battery?", b"50"));
    assert_eq!(r.expect("value"), "50");
    let s = t.stats();
    assert_eq!((s.urgent_sent, s.late_reply), (3, 3));
}

#[tokio::test]
async fn keepalive_sends_command_when_idle() {
    let (sock, mut cfg) = fake().await;
    cfg.keepalive = Duration::from_millis(100);
    let t = connected(&sock, cfg).await;
    for _ in 0..3 {
        answer(&sock, "command", b"ok").await;
    }
    assert!(t.stats().keepalives >= 3);
    // While an rc is active its datagrams keep the link alive.
    t.set_rc([0, 0, 10, 0]);
    let got = during(&sock, Duration::from_millis(350)).await;
    assert!(got.len() > 5 && got.iter().all(|d| d.starts_with("rc")), "{got:?}");
}

#[test]
fn messages_name_the_drone_and_the_command() {
    let drone: SocketAddr = "192.168.10.11:8889".parse().expect("addr");
    let e = TelloError::Timeout {
        drone,
        command: "takeoff".into(),
        after: Duration::from_secs(20),
        attempts: 1,
    };
    assert_eq!(e.to_string(), "tello 192.168.10.11:8889: no reply to \"takeoff\" within 20 s");
    let e = TelloError::Refused { drone, command: "land".into(), reason: String::new() };
    assert_eq!(e.to_string(), "tello 192.168.10.11:8889: \"land\" refused: no reason given");
    assert_eq!(shown(&Command::Ap("lab".into(), "secret".into())), "ap lab ***");
    assert_eq!(DriverConfig::new(drone).bind, "0.0.0.0:0".parse().expect("addr"));
}
