//! A headless Chromium driven over the DevTools protocol (CDP): just the
//! four commands the watch tests need, over one WebSocket.

use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};
use tungstenite::{stream::MaybeTlsStream, Message, WebSocket};

use super::{
    assert_png_is_a_picture, free_base_port, ok, read_trace, tmp, wait_for, watch_state, BIN,
};

/// Chromium, or `None` where it is missing and not required (CI sets
/// `NASHTRACK_REQUIRE_BROWSER=1` after installing it, so there the
/// test cannot quietly pass).
pub fn find() -> Option<PathBuf> {
    let names = ["chromium", "chromium-browser", "google-chrome"];
    let found = std::env::var_os("CHROMIUM").map(PathBuf::from).or_else(|| {
        std::env::var_os("PATH").and_then(|path| {
            std::env::split_paths(&path)
                .flat_map(|d| names.iter().map(move |n| d.join(n)))
                .find(|p| p.is_file())
        })
    });
    if found.is_none() {
        assert!(
            std::env::var_os("NASHTRACK_REQUIRE_BROWSER").is_none(),
            "NASHTRACK_REQUIRE_BROWSER is set but no Chromium was found (apt-get install chromium)"
        );
        eprintln!(
            "SKIPPED: no Chromium here (apt-get install chromium); the browser test did not run"
        );
    }
    found
}

pub struct Browser {
    child: Child,
    ws: WebSocket<MaybeTlsStream<TcpStream>>,
    session: String,
    next: u64,
    _profile: super::RemoveOnDrop,
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Browser {
    /// Starts Chromium headless with a fresh profile, opens `url` in a
    /// 1400 x 1000 page.
    pub fn open(exe: &Path, url: &str) -> Browser {
        let profile = super::tmp(&format!("chromium-{}", std::process::id()));
        let mut child = Command::new(exe)
            .args([
                "--headless=new",
                "--no-sandbox",
                "--disable-gpu",
                "--hide-scrollbars",
                "--no-first-run",
                "--remote-debugging-port=0",
                "--window-size=1400,1000",
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("cannot start Chromium");
        let stderr = child.stderr.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(at) = line.find("ws://") {
                    let _ = tx.send(line[at..].trim().to_string());
                }
            }
        });
        let endpoint = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("Chromium did not say where DevTools listen");
        let (ws, _) = tungstenite::connect(endpoint.as_str()).expect("cannot reach DevTools");
        let mut b = Browser {
            child,
            ws,
            session: String::new(),
            next: 0,
            _profile: super::RemoveOnDrop(profile),
        };
        let target = b.call("Target.createTarget", json!({ "url": "about:blank" }));
        let id = target["targetId"].as_str().unwrap().to_string();
        let attached = b.call(
            "Target.attachToTarget",
            json!({ "targetId": id, "flatten": true }),
        );
        b.session = attached["sessionId"].as_str().unwrap().to_string();
        b.call(
            "Emulation.setDeviceMetricsOverride",
            json!({ "width": 1400, "height": 1000, "deviceScaleFactor": 1, "mobile": false }),
        );
        b.call("Page.navigate", json!({ "url": url }));
        b
    }

    /// Sends one command (to the page once attached) and returns its
    /// result, skipping the events that come in between.
    fn call(&mut self, method: &str, params: Value) -> Value {
        self.next += 1;
        let id = self.next;
        let mut msg = json!({ "id": id, "method": method, "params": params });
        if !self.session.is_empty() {
            msg["sessionId"] = json!(self.session);
        }
        self.ws
            .send(Message::Text(msg.to_string().into()))
            .expect("DevTools went away");
        let deadline = Instant::now() + Duration::from_secs(60);
        while Instant::now() < deadline {
            let Message::Text(text) = self.ws.read().expect("DevTools went away") else {
                continue;
            };
            let v: Value = serde_json::from_str(&text).unwrap();
            if v["id"] == json!(id) {
                assert!(v.get("error").is_none(), "{method}: {v}");
                return v["result"].clone();
            }
        }
        panic!("{method}: no answer in 60 s");
    }

    /// The value of a JavaScript expression in the page.
    pub fn eval(&mut self, expression: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({ "expression": expression, "returnByValue": true }),
        );
        assert!(r.get("exceptionDetails").is_none(), "{expression}: {r}");
        r["result"]["value"].clone()
    }

    /// Waits until `expression` is true in the page (an expression
    /// that throws, e.g. while the page is still loading, is not yet
    /// true).
    pub fn wait(&mut self, limit: Duration, expression: &str) {
        let start = Instant::now();
        let guarded = format!("(() => {{ try {{ return ({expression}) === true; }} catch (e) {{ return false; }} }})()");
        while start.elapsed() < limit {
            if self.eval(&guarded) == json!(true) {
                return;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        panic!("not true after {limit:?} in the page: {expression}");
    }

    /// A PNG of the page as it is shown.
    pub fn screenshot(&mut self) -> Vec<u8> {
        use base64::Engine;
        let r = self.call("Page.captureScreenshot", json!({ "format": "png" }));
        base64::engine::general_purpose::STANDARD
            .decode(r["data"].as_str().unwrap())
            .unwrap()
    }
}

#[test]
fn the_watch_page_shows_a_live_launch_in_a_real_browser() {
    let Some(chromium) = find() else {
        return;
    };
    let base = free_base_port(7);
    let addr = format!("127.0.0.1:{}", base + 6);
    let out = tmp("watch-live.csv");
    let run_id = 0x3a7c_0000_0000_0000u64 + std::process::id() as u64;
    let child = Command::new(BIN)
        // Real time: at least 2000 x 10 ms = 20 s for the browser to watch.
        .args(["launch", "--eps=0.05", "--tau=2", "--q=20", "--ticks=2000"])
        .args(["--h=0.01", "--realtime"])
        .arg(format!("--base-port={base}"))
        .arg(format!("--run-id={run_id}"))
        .arg(format!("--watch={addr}"))
        .arg("--watch-linger=8")
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The JSON state: ticks advancing, every player alive.
    let mut first = None;
    wait_for(
        Duration::from_secs(120),
        "the watcher's state to show ticks",
        || {
            let s = watch_state(&addr);
            let k = s.as_ref().and_then(|s| s["k"].as_u64());
            if let (Some(s), Some(k)) = (&s, k) {
                match first {
                    None => first = Some(k),
                    Some(k0) if k > k0 => {
                        assert_eq!(s["phase"], "running", "{s}");
                        assert!(s["tracking_error"].as_f64().unwrap() > 0.0, "{s}");
                        assert!(s["consensus_error"].as_f64().is_some(), "{s}");
                        assert!(s["t"].as_f64().is_some(), "{s}");
                        let players = s["players"].as_array().unwrap();
                        assert_eq!(players.len(), 5, "{s}");
                        assert!(players.iter().all(|p| p["alive"] == true), "{s}");
                        return true;
                    }
                    _ => {}
                }
            }
            std::thread::sleep(Duration::from_millis(200));
            false
        },
    );
    // The page, in a real browser: the curve grows, the tick counter
    // advances, the plane shows the five players and their targets.
    let mut b = Browser::open(&chromium, &format!("http://{addr}/"));
    b.wait(
        Duration::from_secs(60),
        "document.readyState === 'complete' && document.getElementById('tracking') !== null",
    );
    b.wait(
        Duration::from_secs(60),
        "document.getElementById('tracking').points.numberOfItems > 5",
    );
    let k1 = b.eval("Number(document.body.dataset.k)").as_u64().unwrap();
    let n1 = b
        .eval("document.getElementById('tracking').points.numberOfItems")
        .as_u64()
        .unwrap();
    b.wait(
        Duration::from_secs(60),
        &format!("Number(document.body.dataset.k) > {k1} + 20 && document.getElementById('tracking').points.numberOfItems > {n1}"),
    );
    assert_eq!(
        b.eval("document.querySelectorAll('#plane circle.player').length"),
        5
    );
    assert_eq!(
        b.eval("document.querySelectorAll('#plane path.target').length"),
        5
    );
    assert_eq!(
        b.eval("document.querySelectorAll('#players tbody tr').length"),
        5
    );
    b.wait(
        Duration::from_secs(30),
        "document.querySelectorAll('#plane polyline.trail').length === 5",
    );
    assert_eq!(
        b.eval("document.getElementById('phase').textContent"),
        "running"
    );
    let settings = b.eval("document.getElementById('settings').textContent");
    assert!(
        settings.as_str().unwrap().contains("eps = 0.05"),
        "{settings}"
    );
    // Let the trails grow (200 ticks more on the page), then take the
    // picture.
    let k_now = b
        .eval("Number(document.body.dataset.k)")
        .as_u64()
        .unwrap_or(0);
    b.wait(
        Duration::from_secs(120),
        &format!(
            "Number(document.body.dataset.k) >= {}",
            (k_now + 200).min(2000)
        ),
    );
    let png = b.screenshot();
    let shot = std::env::var_os("NASHTRACK_SCREENSHOT")
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp("watch.png"));
    std::fs::write(&shot, &png).unwrap();
    assert_png_is_a_picture(&shot);
    assert_png_shows_player_colours(&shot, 5);
    // The run ends; the page says so.
    b.wait(
        Duration::from_secs(180),
        "document.getElementById('phase').textContent === 'ended: run complete'",
    );
    let k_end = b.eval("Number(document.body.dataset.k)").as_u64().unwrap();
    assert_eq!(k_end, 2000);
    let summary = ok(&child.wait_with_output().unwrap());
    assert!(summary.contains("watching run"), "{summary}");
    assert_eq!(read_trace(&out).k.len(), 2001);
}

/// The screenshot shows each player's colour (the page's `hsl(i 360 / n,
/// 70 %, 42 %)`): the plane really has `n` coloured players on it.
fn assert_png_shows_player_colours(p: &Path, n: usize) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = info.color_type.samples();
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks(px).collect();
    for i in 0..n {
        let [r, g, b] = hsl(i as f64 * 360.0 / n as f64, 0.70, 0.42);
        let near = |c: &&&[u8]| {
            (c[0] as i32 - r).abs() <= 6
                && (c[1] as i32 - g).abs() <= 6
                && (c[2] as i32 - b).abs() <= 6
        };
        let count = pixels.iter().filter(near).count();
        assert!(
            count >= 40,
            "player {i}'s colour ({r}, {g}, {b}) covers {count} pixels"
        );
    }
}

fn hsl(h: f64, s: f64, l: f64) -> [i32; 3] {
    let c = (1.0 - (2.0 * l - 1.0).abs()) * s;
    let x = c * (1.0 - ((h / 60.0) % 2.0 - 1.0).abs());
    let m = l - c / 2.0;
    let (r, g, b) = match (h / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    [r, g, b].map(|v| ((v + m) * 255.0).round() as i32)
}
