//! Tests of [`super`] (command.rs).

use super::*;

#[test]
fn text_round_trips() {
    let all = [
        Command::Sdk,
        Command::Takeoff,
        Command::Land,
        Command::Emergency,
        Command::Stop,
        Command::StreamOn,
        Command::StreamOff,
        Command::MotorOn,
        Command::MotorOff,
        Command::Move(Direction::Forward, 50),
        Command::Move(Direction::Up, 500),
        Command::Rotate { clockwise: true, degrees: 90 },
        Command::Rotate { clockwise: false, degrees: 1 },
        Command::Flip('b'),
        Command::Go([100, -20, 0], 50),
        Command::Speed(10),
        Command::Rc([-100, 0, 37, 100]),
        Command::Wifi("tello".into(), "secret".into()),
        Command::Ap("lab".into(), "pw123".into()),
        Command::Port(8890, 11111),
        Command::SetFps(Fps::Middle),
        Command::SetBitrate(0),
        Command::SetResolution { high: true },
        Command::Read(Query::Battery),
        Command::Read(Query::Serial),
    ];
    for c in all {
        let text = c.to_string();
        assert_eq!(text.parse::<Command>(), Ok(c.clone()), "{text}");
        assert_eq!(format!("{text}\r\n").parse::<Command>(), Ok(c), "{text} with CRLF");
    }
    assert_eq!(Command::Rc([1, -2, 3, -4]).to_string(), "rc 1 -2 3 -4");
    assert_eq!(Command::Read(Query::Battery).to_string(), "battery?");
}

#[test]
fn out_of_range_is_refused_with_the_value() {
    for bad in [
        "forward 19",
        "forward 501",
        "cw 0",
        "ccw 361",
        "flip x",
        "go 10 10 10 50",
        "go 600 0 0 50",
        "go 100 0 0 5",
        "speed 101",
        "rc 0 0 0 101",
        "rc 0 -128 0 0",
        "port 0 11111",
        "setbitrate 6",
        "setfps fast",
        "setresolution 4k",
    ] {
        match bad.parse::<Command>() {
            Err(CommandError::Argument { command, .. }) => {
                assert_eq!(command, bad.split(' ').next().unwrap_or(""), "{bad}")
            }
            other => panic!("{bad}: {other:?}"),
        }
    }
    assert_eq!("".parse::<Command>(), Err(CommandError::Empty));
    assert_eq!("jump".parse::<Command>(), Err(CommandError::Unknown("jump".into())));
    assert!(matches!(
        "rc 1 2 3".parse::<Command>(),
        Err(CommandError::Arity { expected: 4, got: 3, .. })
    ));
    assert!(matches!("takeoff now".parse::<Command>(), Err(CommandError::Arity { .. })));
    assert!(matches!("forward ten".parse::<Command>(), Err(CommandError::Argument { .. })));
    assert!(matches!("forward 99999999999".parse::<Command>(), Err(CommandError::Argument { .. })));
    assert!(Command::Rc([0, 0, 0, -101]).validate().is_err());
    assert!(Command::Ap("my lab".into(), "x".into()).validate().is_err());
}

/// Found by the `tello_command` fuzz target: `ap \x0c\0…J pw` split at the form feed gave an
/// SSID of NULs that the virtual Tello echoed in `ap?`, a reply no driver can parse.
#[test]
fn wifi_names_that_no_reply_could_carry_are_refused() {
    assert!(matches!(
        "ap \x0c\0\0J coe>".parse::<Command>(),
        Err(CommandError::Argument { what: "ssid", .. })
    ));
    assert!(Command::Wifi("lab".into(), "pw\u{7f}".into()).validate().is_err());
    assert!(Command::Ap("a".repeat(MAX_SSID_LEN + 1), "x".into()).validate().is_err());
    assert!(Command::Ap("a".repeat(MAX_SSID_LEN), "p".repeat(MAX_PASSWORD_LEN)).validate().is_ok());
    assert!(Command::Wifi("lab".into(), "p".repeat(MAX_PASSWORD_LEN + 1)).validate().is_err());
    assert!(Command::Wifi("café".into(), String::new()).validate().is_ok(), "UTF-8, open network");
}

#[test]
fn replies() {
    assert_eq!(Reply::parse(b"ok"), Ok(Reply::Ok));
    assert_eq!(Reply::parse(b"ok\r\n"), Ok(Reply::Ok));
    assert_eq!(Reply::parse(b"error"), Ok(Reply::Error(String::new())));
    assert_eq!(Reply::parse(b"error Not joystick"), Ok(Reply::Error("Not joystick".into())));
    assert_eq!(Reply::parse(b"out of range"), Ok(Reply::Error("out of range".into())));
    assert_eq!(Reply::parse(b"87\r\n"), Ok(Reply::Value("87".into())));
    assert_eq!(Reply::parse(b""), Err("empty"));
    assert_eq!(Reply::parse(b"\xff\xfe"), Err("not_utf8"));
    assert_eq!(Reply::parse(&[b'a'; 300]), Err("oversized"));
    assert_eq!(Reply::parse(b"o\x00k"), Err("control_characters"));
    assert!(Reply::Ok.fits(Answer::OkOrError));
    assert!(!Reply::Ok.fits(Answer::Value), "ok is not a battery level");
    assert!(!Reply::Value("87".into()).fits(Answer::OkOrError));
    assert!(Reply::Error("x".into()).fits(Answer::Value));
    assert_eq!(Reply::Error("Motor stop".into()).to_string(), "error Motor stop");
}

#[test]
fn retry_and_timing_classes() {
    assert!(Command::Land.idempotent() && Command::Read(Query::Sdk).idempotent());
    assert!(!Command::Move(Direction::Left, 30).idempotent());
    assert!(Command::Takeoff.is_manoeuvre() && !Command::Sdk.is_manoeuvre());
    assert_eq!(Command::Rc([0; 4]).answer(), Answer::None);
}
