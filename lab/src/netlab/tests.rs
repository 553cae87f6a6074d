//! The lab's tests. Those that build namespaces need root and iproute2: without them they fail
//! with the preflight message rather than skip. Each uses its own tag, so they run in parallel.

use super::*;
use advswarm_experiment::netlab::{HostSpec, RouterSpec};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Fails the test with the preflight's message where namespaces are unavailable.
fn need_root() {
    if let Err(e) = Lab::preflight() {
        panic!("{e:#}");
    }
}

fn spec(routers: &[(&str, &[&str])], hosts: &[(&str, &str)]) -> LabSpec {
    LabSpec {
        routers: routers
            .iter()
            .map(|(n, l)| RouterSpec {
                name: (*n).into(),
                links: l.iter().map(|s| (*s).into()).collect(),
            })
            .collect(),
        hosts: hosts
            .iter()
            .map(|(n, r)| HostSpec { name: (*n).into(), router: (*r).into() })
            .collect(),
        loss_percent: 0.0,
        delay_ms: 0.0,
        jitter_ms: 0.0,
        follow_topology: true,
        faults: Vec::new(),
    }
}

/// Two sites: r1 with a1, a2 and r2 with b1, b2. Links: 0 r1-r2, 1 a1, 2 a2, 3 b1, 4 b2.
fn two_sites() -> LabSpec {
    spec(&[("r1", &["r2"]), ("r2", &[])], &[("a1", "r1"), ("a2", "r1"), ("b1", "r2"), ("b2", "r2")])
}

fn lab_namespaces(tag: &str) -> Vec<String> {
    let prefix = format!("{tag}-");
    ns::list_netns()
        .expect("ip netns list")
        .into_iter()
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

#[test]
fn spec_validation_names_the_problem() {
    let err = |s: LabSpec| format!("{:#}", s.validate().expect_err("must be rejected"));
    let cycle = spec(&[("r1", &["r2"]), ("r2", &["r3"]), ("r3", &["r1"])], &[]);
    assert!(err(cycle).contains("cycle"));
    let unknown = spec(&[("r1", &[])], &[("a", "r9")]);
    assert!(err(unknown).contains("unknown router \"r9\""));
    let unknown_link = spec(&[("r1", &["r9"])], &[]);
    assert!(err(unknown_link).contains("unknown router \"r9\""));
    let dup = spec(&[("r1", &[])], &[("a", "r1"), ("a", "r1")]);
    assert!(err(dup).contains("duplicate name \"a\""));
    let dup_router_host = spec(&[("r1", &[])], &[("r1", "r1")]);
    assert!(err(dup_router_host).contains("duplicate name"));
    let split = spec(&[("r1", &[]), ("r2", &[])], &[]);
    assert!(err(split).contains("connect every router"));
    let bad_name = spec(&[("r 1", &[])], &[]);
    assert!(err(bad_name).contains("letters, digits"));
    let mut lossy = two_sites();
    lossy.loss_percent = 120.0;
    assert!(err(lossy).contains("loss_percent"));
    // A link named from both sides is one link, not a cycle.
    assert!(spec(&[("r1", &["r2"]), ("r2", &["r1"])], &[]).validate().is_ok());
    two_sites().validate().expect("two sites are valid");
}

#[test]
fn spec_reads_the_netlab_table() {
    let text = r#"
        [experiment]
        name = "ignored here"
        [netlab]
        loss_percent = 2.5
        routers = [{ name = "r1", links = ["r2"] }, { name = "r2" }]
        hosts = [{ name = "a", router = "r1" }]
    "#;
    let s = LabSpec::from_toml(text).expect("parses");
    assert_eq!(s.loss_percent, 2.5);
    assert!(s.follow_topology, "follow_topology defaults to true");
    assert_eq!(s.router_links(), vec![("r1".to_owned(), "r2".to_owned())]);
    let typo = "[netlab]\nrouters = [{ name = \"r1\" }]\nlos_percent = 1\n";
    assert!(format!("{:#}", LabSpec::from_toml(typo).expect_err("typo")).contains("los_percent"));
    assert!(LabSpec::from_toml("[experiment]\n").is_err());
}

#[test]
fn paths_addresses_and_needed_links() {
    let lab = Lab::plan(&two_sites(), "plan1").expect("plan");
    assert_eq!(lab.path("a1", "b1"), vec![1, 0, 3]);
    assert_eq!(lab.path("b1", "a1"), vec![3, 0, 1]);
    assert_eq!(lab.path("a1", "a2"), vec![1, 2]);
    assert_eq!(lab.path("a1", "a1"), Vec::<usize>::new());
    assert_eq!(lab.path("a1", "nobody"), Vec::<usize>::new());
    let pairs = |p: &[(&str, &str)]| -> Vec<(String, String)> {
        p.iter().map(|(a, b)| ((*a).into(), (*b).into())).collect()
    };
    assert_eq!(lab.needed_links(&pairs(&[("a1", "a2")])), [false, true, true, false, false]);
    assert_eq!(
        lab.needed_links(&pairs(&[("a1", "a2"), ("b2", "a2")])),
        [true, true, true, false, true]
    );
    assert_eq!(lab.needed_links(&[]), [false; 5]);
    assert_eq!(lab.netns("b2"), Some("plan1-b2"));
    assert_eq!(lab.router_ip("r1", "r2"), Some(Ipv4Addr::new(10, 201, 0, 1)));
    assert_eq!(lab.router_ip("r2", "r1"), Some(Ipv4Addr::new(10, 201, 0, 2)));
    assert_eq!(lab.router_ip("r1", "a1"), Some(Ipv4Addr::new(10, 201, 0, 5)));
    assert_eq!(lab.ip("a1"), Some(Ipv4Addr::new(10, 201, 0, 6)));
    assert_eq!(lab.ip("b2"), Some(Ipv4Addr::new(10, 201, 0, 18)));
    assert_eq!(lab.router_ip("r1", "b1"), None, "b1 is not attached to r1");
    // r1 reaches b1's subnet through r2; a host sends everything to its router.
    let r1 = lab.node("r1").expect("r1");
    let to_b1 = lab.routes.iter().find(|r| r.node == r1 && r.dest == "10.201.0.12/30");
    assert_eq!(to_b1.map(|r| (r.via, r.link)), Some((Ipv4Addr::new(10, 201, 0, 2), 0)));
    assert!(Lab::plan(&two_sites(), "Bad-Tag").is_err());
}

/// A TCP echo server on `addr` inside `ns`, serving until `stop` is set (or 60 s).
fn echo_server(ns: &str, addr: SocketAddr, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
    // The socket lives in the namespace it was created in, whichever thread uses it.
    let listener = ns::in_netns(ns, || TcpListener::bind(addr))
        .expect("enter namespace")
        .expect("bind the echo server");
    listener.set_nonblocking(true).expect("nonblocking");
    std::thread::spawn(move || {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !stop.load(Ordering::Relaxed) && Instant::now() < deadline {
            match listener.accept() {
                Ok((mut s, _)) => {
                    let _ = s.set_nonblocking(false);
                    let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
                    let mut buf = [0; 1024];
                    while let Ok(n @ 1..) = s.read(&mut buf) {
                        if s.write_all(&buf[..n]).is_err() {
                            break;
                        }
                    }
                }
                Err(_) => std::thread::sleep(Duration::from_millis(5)),
            }
        }
    })
}

/// Connects from inside `ns` to `to` (1 s timeout), sends a line and reads the echo.
fn echo_from(ns: &str, to: SocketAddr) -> Result<(), String> {
    let stream = ns::in_netns(ns, || TcpStream::connect_timeout(&to, Duration::from_secs(1)))
        .map_err(|e| format!("{e:#}"))?;
    let mut s = stream.map_err(|e| format!("connect {to}: {e}"))?;
    s.set_read_timeout(Some(Duration::from_secs(2))).map_err(|e| e.to_string())?;
    s.write_all(b"ping\n").map_err(|e| format!("write: {e}"))?;
    let mut back = [0; 5];
    s.read_exact(&mut back).map_err(|e| format!("read: {e}"))?;
    if &back == b"ping\n" { Ok(()) } else { Err(format!("echo gave {back:?}")) }
}

#[test]
fn echo_across_routers_and_partitions() {
    need_root();
    let tag = Lab::new_tag();
    let mut lab = Lab::build(&two_sites(), &tag).expect("build");
    let stop = Arc::new(AtomicBool::new(false));
    let ip = |n: &str| lab.ip(n).expect("address");
    let b1 = SocketAddr::from((ip("b1"), 7000));
    let a2 = SocketAddr::from((ip("a2"), 7000));
    let servers = [
        echo_server(lab.netns("b1").expect("b1"), b1, stop.clone()),
        echo_server(lab.netns("a2").expect("a2"), a2, stop.clone()),
    ];
    let a1 = lab.netns("a1").expect("a1").to_owned();
    echo_from(&a1, b1).expect("a1 -> b1 through r1 and r2");
    echo_from(&a1, a2).expect("a1 -> a2 through r1");
    // Routers are reachable too (a host's summary route, a router's per-link routes).
    // Nothing listens there: a refusal (RST) proves the path, a timeout or unreachable not.
    let r2 = SocketAddr::from((lab.router_ip("r2", "b2").expect("r2"), 7999));
    let refused = ns::in_netns(&a1, || TcpStream::connect_timeout(&r2, Duration::from_secs(1)))
        .expect("netns")
        .expect_err("nothing listens on r2");
    assert_eq!(refused.kind(), std::io::ErrorKind::ConnectionRefused, "a1 -> r2 at {r2}");

    lab.set_link(0, false).expect("r1-r2 down");
    lab.set_link(0, false).expect("down twice is fine");
    assert!(!lab.links()[0].up);
    assert!(echo_from(&a1, b1).is_err(), "the partition must cut a1 from b1");
    echo_from(&a1, a2).expect("a1 -> a2 does not cross r1-r2");
    lab.set_link(0, true).expect("r1-r2 up");
    lab.set_link(0, true).expect("up twice is fine");
    echo_from(&a1, b1).expect("the link is back, with its routes");

    // A host's own link: its summary route must come back as well.
    lab.set_link(1, false).expect("a1 down");
    assert!(echo_from(&a1, a2).is_err());
    lab.set_link(1, true).expect("a1 up");
    echo_from(&a1, a2).expect("a1's route is back");
    stop.store(true, Ordering::Relaxed);
    for s in servers {
        s.join().expect("echo server");
    }
    lab.teardown().expect("teardown");
    assert!(lab_namespaces(&tag).is_empty());
}

#[test]
fn loss_drops_about_the_set_share() {
    need_root();
    let mut s = spec(&[("r", &[])], &[("h", "r")]);
    s.loss_percent = 30.0;
    let tag = Lab::new_tag();
    let lab = Lab::build(&s, &tag).expect("build");
    let to = SocketAddr::from((lab.router_ip("r", "h").expect("r"), 7001));
    let rx = ns::in_netns(lab.netns("r").expect("r"), || UdpSocket::bind(to))
        .expect("netns")
        .expect("bind");
    rx.set_read_timeout(Some(Duration::from_millis(300))).expect("timeout");
    let tx = ns::in_netns(lab.netns("h").expect("h"), || UdpSocket::bind("0.0.0.0:0"))
        .expect("netns")
        .expect("bind");
    const N: usize = 2000;
    let received = Arc::new(Mutex::new(0usize));
    let counter = received.clone();
    // Receive while sending, so the socket buffer does not overflow and add its own loss.
    let reader = std::thread::spawn(move || {
        let mut buf = [0; 64];
        while rx.recv(&mut buf).is_ok() {
            *counter.lock().expect("counter") += 1;
        }
    });
    for i in 0..N {
        tx.send_to(&(i as u32).to_le_bytes(), to).expect("send");
        if i % 100 == 99 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    reader.join().expect("reader");
    let share = *received.lock().expect("counter") as f64 / N as f64;
    eprintln!("loss 30 %: delivered {share:.3} of {N} datagrams");
    // One link crossed, 70 % expected; binomial sd ≈ 1 %.
    assert!((0.62..0.78).contains(&share), "delivered {share:.3}, expected about 0.70");
    drop(lab);
    assert!(lab_namespaces(&tag).is_empty());
}

#[test]
fn command_runs_inside_the_host() {
    need_root();
    let tag = Lab::new_tag();
    let lab = Lab::build(&spec(&[("r", &[])], &[("h", "r")]), &tag).expect("build");
    let out = lab
        .command("h", Path::new("ip"))
        .args(["-4", "-o", "addr", "show"])
        .output()
        .expect("ip runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&lab.ip("h").expect("h").to_string()), "{text}");
    assert!(!lab.command("nobody", Path::new("true")).status().expect("runs").success());
    lab.teardown().expect("teardown");
}

#[test]
fn teardown_and_drop_remove_every_namespace() {
    need_root();
    let tag = Lab::new_tag();
    let hosts = [("h1", "r1"), ("h2", "r1"), ("h3", "r2"), ("h4", "r2"), ("h5", "r2")];
    let started = Instant::now();
    let lab = Lab::build(&spec(&[("r1", &["r2"]), ("r2", &[])], &hosts), &tag).expect("build");
    let built = started.elapsed();
    assert_eq!(lab_namespaces(&tag).len(), 7);
    assert!(ns::marker_path(&tag).exists());
    let started = Instant::now();
    lab.teardown().expect("teardown");
    eprintln!("2 routers + 5 hosts: build {built:?}, teardown {:?}", started.elapsed());
    assert!(lab_namespaces(&tag).is_empty());
    assert!(!ns::marker_path(&tag).exists());

    let tag = Lab::new_tag();
    let panicked = std::panic::catch_unwind(|| {
        let _lab = Lab::build(&two_sites(), &tag).expect("build");
        assert_eq!(lab_namespaces(&tag).len(), 6);
        panic!("a test failing with a lab up");
    });
    assert!(panicked.is_err());
    assert!(lab_namespaces(&tag).is_empty(), "Drop must remove the namespaces");
    assert!(!ns::marker_path(&tag).exists());
}

#[test]
fn a_failed_build_removes_what_it_made() {
    need_root();
    let tag = Lab::new_tag();
    // A namespace already there makes the third `ip netns add` fail half way.
    let squatter = format!("{tag}-h");
    ns::ip(&["netns", "add", &squatter]).expect("add");
    let err = Lab::build(&spec(&[("r", &[])], &[("g", "r"), ("h", "r")]), &tag)
        .expect_err("the build must fail");
    assert!(format!("{err:#}").contains(&squatter), "{err:#}");
    assert_eq!(lab_namespaces(&tag), vec![squatter.clone()], "only the squatter is left");
    assert!(!ns::marker_path(&tag).exists());
    ns::delete_netns(&squatter).expect("delete");
}

#[test]
fn cleanup_stale_removes_labs_of_dead_owners_only() {
    need_root();
    let dead = {
        let mut child = Command::new("true").spawn().expect("spawn");
        let pid = child.id();
        child.wait().expect("wait");
        pid
    };
    let tag = Lab::new_tag();
    let lab = Lab::build(&spec(&[("r", &[])], &[("h", "r")]), &tag).expect("build");
    let kept_tag = Lab::new_tag();
    let kept = Lab::build(&spec(&[("r", &[])], &[]), &kept_tag).expect("build");
    let names = |t: &str| vec![format!("{t}-r"), format!("{t}-h")];
    let orphan =
        |t: &str, keep| ns::Marker { pid: dead, start_time: 1, keep, namespaces: names(t) };
    ns::write_marker(&tag, &orphan(&tag, false)).expect("marker");
    ns::write_marker(&kept_tag, &orphan(&kept_tag, true)).expect("marker");
    // Other tests' labs are owned by this live process and must survive. (Labs of other
    // processes on this machine may go too, if their owner is dead: that is cleanup's job.)
    let live: Vec<String> = ns::marker_tags()
        .into_iter()
        .filter(|t| ns::read_marker(t).ok().flatten().is_some_and(|m| m.pid == std::process::id()))
        .collect();
    let removed = cleanup_stale().expect("cleanup");
    let mine: Vec<&String> = removed.iter().filter(|n| n.starts_with(&format!("{tag}-"))).collect();
    assert_eq!(mine, names(&tag).iter().collect::<Vec<_>>(), "{removed:?}");
    for t in live {
        assert!(!removed.iter().any(|n| n.starts_with(&format!("{t}-"))), "{t}: {removed:?}");
    }
    assert!(lab_namespaces(&tag).is_empty());
    assert!(!ns::marker_path(&tag).exists());
    assert_eq!(lab_namespaces(&kept_tag).len(), 1, "a kept lab stays");
    drop(lab); // finds nothing left, and says nothing worse than that
    assert_eq!(remove(&kept_tag).expect("netlab down"), vec![format!("{kept_tag}-r")]);
    assert!(lab_namespaces(&kept_tag).is_empty());
    drop(kept);
}

/// A tokio echo server on loopback; returns its address.
async fn tokio_echo() -> SocketAddr {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(async move {
        while let Ok((mut s, _)) = listener.accept().await {
            tokio::spawn(async move {
                let (mut r, mut w) = s.split();
                let _ = tokio::io::copy(&mut r, &mut w).await;
            });
        }
    });
    addr
}

/// A proxy on loopback in front of `upstream`; returns its address, stats and stopper.
async fn start_proxy(
    upstream: SocketAddr,
    delay_ms: u64,
    jitter_ms: u64,
) -> (SocketAddr, Arc<proxy::ProxyStats>, tokio::sync::oneshot::Sender<()>) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let stats = Arc::new(proxy::ProxyStats::default());
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let cfg = proxy::DelayConfig {
        delay: Duration::from_millis(delay_ms),
        jitter: Duration::from_millis(jitter_ms),
        seed: 7,
    };
    tokio::spawn(proxy::serve(listener, upstream, cfg, stats.clone(), async {
        let _ = stop_rx.await;
    }));
    (addr, stats, stop_tx)
}

#[tokio::test]
async fn proxy_adds_the_delay_each_way() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let (addr, stats, stop) = start_proxy(tokio_echo().await, 40, 0).await;
    let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    for _ in 0..3 {
        let t0 = tokio::time::Instant::now();
        s.write_all(b"x").await.expect("write");
        let mut b = [0; 1];
        tokio::time::timeout(Duration::from_secs(5), s.read_exact(&mut b))
            .await
            .expect("echo in time")
            .expect("read");
        let rtt = t0.elapsed();
        assert!(rtt >= Duration::from_millis(80), "round trip {rtt:?} < 2 × 40 ms");
        assert!(rtt < Duration::from_millis(400), "round trip {rtt:?}");
    }
    drop(s);
    let _ = stop.send(());
    assert_eq!(stats.connections.load(Ordering::Relaxed), 1);
    assert_eq!(stats.bytes_up.load(Ordering::Relaxed), 3);
}

#[tokio::test]
async fn proxy_keeps_byte_order_under_jitter() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let (addr, stats, stop) = start_proxy(tokio_echo().await, 1, 15).await;
    let s = tokio::net::TcpStream::connect(addr).await.expect("connect");
    let (mut r, mut w) = s.into_split();
    // Many small writes (each likely its own chunk with its own jitter), then a large one.
    let mut sent = Vec::new();
    for i in 0u32..300 {
        sent.extend_from_slice(&i.to_le_bytes());
    }
    sent.extend((0..1_000_000u32).map(|i| (i % 251) as u8));
    let data = sent.clone();
    let writer = tokio::spawn(async move {
        for chunk in data[..1200].chunks(4) {
            w.write_all(chunk).await.expect("write");
            tokio::task::yield_now().await;
        }
        w.write_all(&data[1200..]).await.expect("write");
        // The half close travels through the proxy and the echo back to us as EOF.
        w.shutdown().await.expect("shutdown");
    });
    let mut got = Vec::new();
    tokio::time::timeout(Duration::from_secs(20), r.read_to_end(&mut got))
        .await
        .expect("the echo ends in time")
        .expect("read");
    writer.await.expect("writer");
    assert_eq!(got.len(), sent.len());
    assert!(got == sent, "bytes reordered or changed");
    let _ = stop.send(());
    assert_eq!(stats.bytes_down.load(Ordering::Relaxed), sent.len() as u64);
}

#[tokio::test]
async fn proxy_survives_a_dead_upstream() {
    // Nothing listens on the upstream: the client's connection closes, the proxy goes on.
    let dead = TcpListener::bind("127.0.0.1:0").expect("bind");
    let upstream = dead.local_addr().expect("addr");
    drop(dead);
    let (addr, stats, stop) = start_proxy(upstream, 1, 0).await;
    for _ in 0..2 {
        use tokio::io::AsyncReadExt;
        let mut s = tokio::net::TcpStream::connect(addr).await.expect("connect");
        let mut b = [0; 1];
        let n = tokio::time::timeout(Duration::from_secs(5), s.read(&mut b)).await.expect("closed");
        assert!(matches!(n, Ok(0) | Err(_)));
    }
    assert_eq!(stats.failed_connects.load(Ordering::Relaxed), 2);
    let _ = stop.send(());
}

#[test]
fn an_experiment_file_takes_a_netlab_section() {
    let path =
        Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("configs/paper/exp01.toml");
    let base = std::fs::read_to_string(&path).expect("exp01.toml");
    let exp: advswarm_experiment::ExperimentConfig = toml::from_str(&base).expect("parses");
    let hosts: Vec<String> = exp
        .robots
        .iter()
        .map(|r| format!("{{ name = \"{}\", router = \"hub\" }}", r.name))
        .collect();
    let with = |hosts: &str| {
        let text =
            format!("{base}\n[netlab]\nrouters = [{{ name = \"hub\" }}]\nhosts = [{hosts}]\n");
        let exp: advswarm_experiment::ExperimentConfig = toml::from_str(&text).expect("parses");
        advswarm_experiment::Experiment::from_config(exp)
    };
    let exp = with(&hosts.join(", ")).expect("valid");
    assert_eq!(exp.netlab.as_ref().map(|l| l.hosts.len()), Some(hosts.len()));
    let stranger = with(&format!("{}, {{ name = \"zz\", router = \"hub\" }}", hosts.join(", ")))
        .expect_err("zz is no robot");
    // And every robot needs a host.
    let missing = with("{ name = \"r1\", router = \"hub\" }").expect_err("r2 has no host");
    assert!(format!("{missing:#}").contains("\"r2\" has no host"), "{missing:#}");
    assert!(format!("{stranger:#}").contains("\"zz\""));
    assert!(LabSpec::from_toml(&base).is_err(), "no [netlab] in exp01");
}
