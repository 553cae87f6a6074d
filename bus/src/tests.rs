use super::*;
use advswarm_protocol::{CameraFrame, Header, Image, ImageEncoding, RobotId, SwarmName};

/// A payload that is not one camera frame (garbage, a truncated frame, a frame with bytes
/// after it) is a counted drop, not a panic.
#[test]
fn a_bad_frame_payload_is_a_counted_drop() {
    use advswarm_protocol::encode;
    let header = Header::new(SwarmName::new("test").unwrap(), RobotId::new("r1").unwrap(), 3, 0);
    let frame = encode(&CameraFrame {
        header,
        width: 2,
        height: 1,
        image: Some(Image { encoding: ImageEncoding::Rgb8, data: vec![1u8; 6].into() }),
        oracle_boxes: Vec::new(),
    });
    let mut trailing = frame.clone();
    trailing.push(0);
    let mut drops = DropCounts::default();
    for bad in [vec![0xffu8; 40], frame[..frame.len() - 3].to_vec(), trailing] {
        let got: Option<CameraFrame> =
            decode_counted_shared(&Payload::from(bad), "advswarm/test/r1/camera", &mut drops);
        assert!(got.is_none());
    }
    assert_eq!(drops.total(), 3);
}

/// A one-slice payload is shared as it is, not copied.
#[test]
fn one_slice_is_shared_in_place() {
    let payload = Payload::from(vec![7u8; 4096]);
    let at = payload.slices().next().unwrap().as_ptr();
    let buffer = shared(&payload);
    assert_eq!(buffer.as_ptr(), at);
    assert_eq!(buffer.len(), 4096);
    assert!(shared(&Payload::default()).is_empty());
}

/// Publishes one raw 640x480 frame from `a` to `b` and checks it arrives whole: the payload
/// as Zenoh handed it over.
async fn frame_across(a: &Session, b: &Session) -> Payload {
    let key: KeyExpr<'static> = KeyExpr::new("advswarm/test/r1/camera").unwrap();
    let (tx, mut rx) = mpsc::unbounded_channel();
    let _sub = subscribe(b, key.clone(), (), tx).await.unwrap();
    let mut out = Outlet::declare(a, key).await.unwrap();
    let frame = test_frame("r1", 7, (640, 480));
    let (inbound, ()) = until_received(&mut rx, async || out.send(&frame).await.unwrap()).await;
    let joined = shared(&inbound.payload);
    let got: CameraFrame = decode_shared(&joined).unwrap();
    assert_eq!(got, frame);
    // The decoded pixels are a slice of the joined buffer, never a copy of their own.
    let data = &got.image.as_ref().unwrap().data;
    assert!(joined.as_ptr_range().contains(&data.as_ptr()), "the pixels were copied again");
    let mut drops = DropCounts::default();
    let counted: CameraFrame =
        decode_counted_shared(&inbound.payload, &inbound.key, &mut drops).unwrap();
    assert_eq!(counted, frame);
    inbound.payload
}

/// Without shared memory a raw 640x480 frame crosses a loopback link as Zenoh's fragments,
/// which `shared` joins once: one copy on the receiving side (decode used to make a second).
#[test]
fn a_frame_crosses_a_link_and_is_copied_once() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let (a, b) = loopback_pair(Some(false)).await.unwrap();
        let payload = frame_across(&a, &b).await;
        assert!(payload.slices().count() > 1, "a frame is more than one batch");
        drop((a, b));
    });
}

/// With shared memory (the default) the same frame arrives as one slice — the publisher's
/// shared-memory chunk, not 15 fragments through the socket — so the receiver copies nothing:
/// `shared` takes the slice in place and the pixels are decoded as a part of it.
#[test]
fn a_frame_to_a_session_on_this_host_goes_through_shared_memory() {
    if let Some(why) = shared_memory::refusal() {
        eprintln!("skipped: {why}");
        return;
    }
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let (a, b) = loopback_pair(None).await.unwrap();
        // The first large message may go over the link while the lazily made pool starts.
        let mut payload = frame_across(&a, &b).await;
        for _ in 0..50 {
            if payload.slices().count() == 1 {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
            payload = frame_across(&a, &b).await;
        }
        assert_eq!(payload.slices().count(), 1, "the frame came through the socket");
        let at = payload.slices().next().unwrap().as_ptr();
        assert_eq!(shared(&payload).as_ptr(), at, "the shared-memory slice was copied");
        drop((a, b));
    });
}

/// An outlet's handle publishes from a plain thread (a render thread is one): what arrives is
/// the payload it returns, which the outlet then keeps for a resend.
#[test]
fn a_handle_publishes_from_a_plain_thread() {
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let (a, b) = loopback_pair(None).await.unwrap();
        let key: KeyExpr<'static> = KeyExpr::new("advswarm/test/r2/camera").unwrap();
        let (tx, mut rx) = mpsc::unbounded_channel();
        let _sub = subscribe(&b, key.clone(), (), tx).await.unwrap();
        let mut out = Outlet::declare(&a, key).await.unwrap();
        let frame = test_frame("r2", 3, (320, 240));
        let (inbound, sent) = until_received(&mut rx, async || {
            let (handle, message) = (out.handle(), frame.clone());
            std::thread::spawn(move || handle.send_blocking(&message, 1024))
                .join()
                .expect("the publishing thread")
                .expect("published")
        })
        .await;
        assert_eq!(inbound.payload.to_bytes(), sent.to_bytes());
        let got: CameraFrame = decode(&sent.to_bytes()).unwrap();
        assert_eq!(got, frame);
        out.keep_last(sent.clone());
        assert_eq!(out.last().to_bytes(), sent.to_bytes());
        drop((a, b));
    });
}

/// A raw frame of `robot` at `tick` with patterned pixels.
fn test_frame(robot: &str, tick: u64, (width, height): (u32, u32)) -> CameraFrame {
    let pixels: Vec<u8> = (0..width * height * 3).map(|i| (i % 251) as u8).collect();
    let header =
        Header::new(SwarmName::new("test").unwrap(), RobotId::new(robot).unwrap(), tick, 0);
    CameraFrame {
        header,
        width,
        height,
        image: Some(Image { encoding: ImageEncoding::Rgb8, data: pixels.into() }),
        oracle_boxes: Vec::new(),
    }
}

/// Sends with `send` until a sample arrives on `rx` (a put before the link is up is lost),
/// 50 tries of 200 ms at most; the sample and what the last send returned.
async fn until_received<T, R>(
    rx: &mut mpsc::UnboundedReceiver<Inbound<T>>,
    mut send: impl AsyncFnMut() -> R,
) -> (Inbound<T>, R) {
    for _ in 0..50 {
        let sent = send().await;
        match tokio::time::timeout(std::time::Duration::from_millis(200), rx.recv()).await {
            Ok(Some(inbound)) => return (inbound, sent),
            Ok(None) => panic!("subscriber gone"),
            Err(_) => {}
        }
    }
    panic!("nothing through the link in 10 s");
}

/// Every session we configure without a file queues a whole camera frame per link.
#[test]
fn our_sessions_queue_a_whole_frame() {
    for mode in [SessionMode::Client, SessionMode::Peer, SessionMode::Router] {
        let spec = SessionSpec { mode: Some(mode), ..SessionSpec::default() };
        let cfg = zenoh_config(&spec).unwrap();
        let queue = cfg.get_json("transport/link/tx/queue/size/data").unwrap();
        assert_eq!(queue, TX_QUEUE_DATA.to_string(), "{mode:?}");
    }
}

/// `[network] shared_memory` reaches Zenoh's configuration; unset, Zenoh's default (on).
#[test]
fn shared_memory_is_configured_as_asked() {
    let enabled = |shared_memory| {
        let spec =
            SessionSpec { mode: Some(SessionMode::Peer), shared_memory, ..SessionSpec::default() };
        zenoh_config(&spec).unwrap().get_json("transport/shared_memory/enabled").unwrap()
    };
    // On where the memlock limit allows (root here and in CI), else off with the reason.
    let here = if shared_memory::refusal().is_none() { "true" } else { "false" };
    assert_eq!(enabled(Some(false)), "false");
    assert_eq!(enabled(Some(true)), here);
    assert_eq!(enabled(None), here);
    let exp: advswarm_experiment::NetworkSection = toml::from_str("shared_memory = false").unwrap();
    assert!(!exp.shared_memory);
    assert!(advswarm_experiment::NetworkSection::default().shared_memory);
    // Not a bool: an error that names the field, not a silent default.
    let bad = toml::from_str::<advswarm_experiment::NetworkSection>("shared_memory = \"yes\"");
    assert!(bad.unwrap_err().to_string().contains("shared_memory"));
}
