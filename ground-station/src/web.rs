//! The HTTP side: the embedded dashboard, the JSON API under `/api/` and the `/ws` WebSocket.
//!
//! Viewing and e-stop need no credentials (anyone at the console must be able to stop a boat);
//! every other command needs `Authorization: Bearer <operator token>`. A command answers 200
//! once the vessel acked it, 409 with the vessel's reason if it refused, 504 if it did not
//! answer in time; a missing or wrong token is 401 and changes nothing.

use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::Bytes;
use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use futures::{SinkExt, StreamExt};
use serde::Deserialize;
use serde_json::json;
use shared::geodesy::{Geodetic, LocalNed};
use shared::keys::VesselId;
use shared::messages::{Command, GeodeticPosition, NorthEast, ThrusterSetpoint};
use shared::mission::{MissionSpec, resolve_waypoints};

use crate::recording::RecorderError;
use crate::station::{CommandOutcome, Station};

/// Shared state of every handler.
#[derive(Debug, Clone)]
pub struct AppState {
    /// The station.
    pub station: Arc<Station>,
    /// The operator token commands must carry.
    pub operator_token: Arc<str>,
}

/// Every way a request can fail, as the client sees it.
#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// No or wrong operator token.
    #[error("this command needs the operator token (Authorization: Bearer TOKEN)")]
    Unauthorized,
    /// No such vessel.
    #[error("no vessel {0:?} is known to this station")]
    UnknownVessel(String),
    /// The request itself is wrong.
    #[error("bad request: {0}")]
    BadRequest(String),
    /// The vessel refused.
    #[error("{vessel} refused: {reason}")]
    Refused {
        /// The vessel.
        vessel: VesselId,
        /// Its reason.
        reason: String,
    },
    /// Nothing of that kind yet.
    #[error("{0}")]
    NotFound(String),
    /// The request conflicts with the station's state (a recording already runs, or none).
    #[error("{0}")]
    Conflict(String),
    /// The vessel did not answer.
    #[error("{0} did not answer in time")]
    Timeout(VesselId),
    /// Something on our side; details go to the log, not the client.
    #[error("internal error")]
    Internal(#[source] anyhow::Error),
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = match &self {
            ApiError::Unauthorized => StatusCode::UNAUTHORIZED,
            ApiError::UnknownVessel(_) | ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::Refused { .. } | ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::Timeout(_) => StatusCode::GATEWAY_TIMEOUT,
            ApiError::Internal(e) => {
                tracing::error!("request failed: {e:#}");
                StatusCode::INTERNAL_SERVER_ERROR
            }
        };
        let mut body = json!({ "error": self.to_string() });
        if let ApiError::Refused { reason, .. } = &self {
            body["reason"] = json!(reason);
        }
        let mut response = (status, axum::Json(body)).into_response();
        if status == StatusCode::UNAUTHORIZED {
            response.headers_mut().insert(
                header::WWW_AUTHENTICATE,
                header::HeaderValue::from_static("Bearer"),
            );
        }
        response
    }
}

/// The largest request body the API reads: a mission of the most waypoints allowed is ~20 kB.
pub const MAX_BODY_BYTES: usize = 64 * 1024;
/// The longest a request may take from its headers to its answer (a command waits at most
/// 1.5 s for its vessel): a client that sends its body slowly gets 408.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(10);
/// The longest a client may take to send a request's headers before the connection closes.
pub const HEADER_READ_TIMEOUT: Duration = Duration::from_secs(10);
/// The most connections served at once; further clients wait in the listen queue.
pub const MAX_CONNECTIONS: usize = 512;

/// Serve `router` on `listener` over HTTP/1.1 (with WebSocket upgrades) until the task is
/// dropped: no Nagle (telemetry frames are small and latency matters more than packet
/// count), [`HEADER_READ_TIMEOUT`] per request, at most [`MAX_CONNECTIONS`] at once.
pub async fn serve_http(listener: tokio::net::TcpListener, router: Router) {
    let slots = Arc::new(tokio::sync::Semaphore::new(MAX_CONNECTIONS));
    loop {
        let Ok(permit) = slots.clone().acquire_owned().await else {
            return;
        };
        let tcp = match listener.accept().await {
            Ok((tcp, _)) => tcp,
            Err(e) => {
                // Out of file descriptors and the like: back off instead of spinning.
                tracing::warn!("accepting an HTTP connection: {e}");
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
        };
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::debug!("TCP_NODELAY: {e}");
        }
        let service = hyper_util::service::TowerToHyperService::new(router.clone());
        tokio::spawn(async move {
            let connection = hyper::server::conn::http1::Builder::new()
                .timer(hyper_util::rt::TokioTimer::new())
                .header_read_timeout(HEADER_READ_TIMEOUT)
                .serve_connection(hyper_util::rt::TokioIo::new(tcp), service)
                .with_upgrades();
            if let Err(e) = connection.await {
                tracing::debug!("HTTP connection ended: {e}");
            }
            drop(permit);
        });
    }
}

/// Every request: a body announced over [`MAX_BODY_BYTES`] refused at once (413), answered
/// within [`REQUEST_TIMEOUT`] (408 otherwise), and every API error
/// as JSON `{"error"}`, including those axum produces itself (no route, wrong method, body
/// too large, wrong content).
async fn guard(request: axum::extract::Request, next: axum::middleware::Next) -> Response {
    let api = request.uri().path().starts_with("/api/");
    let announced = request
        .headers()
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok()?.parse::<u64>().ok());
    if announced.is_some_and(|n| n > MAX_BODY_BYTES as u64) {
        // Refused before a byte of it is read (the extractors' own limit only trips once
        // the body has arrived, or a slow sender has held the request for its timeout).
        let error = format!("length limit exceeded: bodies are at most {MAX_BODY_BYTES} bytes");
        return (
            StatusCode::PAYLOAD_TOO_LARGE,
            axum::Json(json!({ "error": error })),
        )
            .into_response();
    }
    let Ok(response) = tokio::time::timeout(REQUEST_TIMEOUT, next.run(request)).await else {
        let error = format!(
            "the request was not complete and answered within {} s",
            REQUEST_TIMEOUT.as_secs()
        );
        return (
            StatusCode::REQUEST_TIMEOUT,
            axum::Json(json!({ "error": error })),
        )
            .into_response();
    };
    let status = response.status();
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .is_some_and(|v| v.as_bytes().starts_with(b"application/json"));
    if !api || is_json || !(status.is_client_error() || status.is_server_error()) {
        return response;
    }
    let (parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, 4096).await.unwrap_or_default();
    let mut error = String::from_utf8_lossy(&text).trim().to_owned();
    if error.is_empty() {
        error = status
            .canonical_reason()
            .unwrap_or("request refused")
            .to_lowercase();
    }
    let mut out = (status, axum::Json(json!({ "error": error }))).into_response();
    for (name, value) in &parts.headers {
        if name != header::CONTENT_TYPE && name != header::CONTENT_LENGTH {
            out.headers_mut().insert(name.clone(), value.clone());
        }
    }
    out
}

/// The router.
pub fn app(state: AppState) -> Router {
    Router::new()
        .route("/", get(index))
        .route("/index.html", get(index))
        .route("/app.js", get(app_js))
        .route("/style.css", get(style_css))
        .route("/api/fleet", get(fleet))
        .route("/api/vessels/{id}", get(vessel))
        .route("/api/vessels/{id}/map", get(vessel_map))
        .route("/api/vessels/{id}/task", get(vessel_task))
        .route("/api/vessels/{id}/arm", post(arm))
        .route("/api/vessels/{id}/estop", post(estop))
        .route("/api/vessels/{id}/remote", post(remote))
        .route("/api/vessels/{id}/mission", post(mission))
        .route("/api/estop", post(estop_all))
        .route("/api/recording", get(recording_status))
        .route("/api/recording/start", post(recording_start))
        .route("/api/recording/stop", post(recording_stop))
        .route("/api/recordings", get(recordings))
        .route("/api/recordings/{file}", get(recording_file))
        .route("/api/replay", get(replay_status).post(replay_control))
        .route("/ws", get(ws))
        .fallback(no_route)
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(axum::middleware::from_fn(guard))
        .with_state(state)
}

async fn no_route(uri: axum::http::Uri) -> ApiError {
    ApiError::NotFound(format!("no such page or endpoint: {}", uri.path()))
}

async fn index() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "text/html; charset=utf-8")],
        include_str!("../../web/index.html"),
    )
}

async fn app_js() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        include_str!("../../web/app.js"),
    )
}

async fn style_css() -> impl IntoResponse {
    (
        [(header::CONTENT_TYPE, "text/css; charset=utf-8")],
        include_str!("../../web/style.css"),
    )
}

fn authorize(state: &AppState, headers: &HeaderMap) -> Result<(), ApiError> {
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .ok_or(ApiError::Unauthorized)?;
    if constant_time_eq(given.trim().as_bytes(), state.operator_token.as_bytes()) {
        Ok(())
    } else {
        Err(ApiError::Unauthorized)
    }
}

/// Whether `given` is `expected`, in a time that tells nothing of either: both are hashed
/// (SHA-256, whatever their lengths) and every byte of the two digests is compared, so neither
/// where a guess first differs nor the token's length shows in the timing.
fn constant_time_eq(given: &[u8], expected: &[u8]) -> bool {
    use ring::digest::{SHA256, digest};
    let (a, b) = (digest(&SHA256, given), digest(&SHA256, expected));
    let diff = a
        .as_ref()
        .iter()
        .zip(b.as_ref())
        .fold(0u8, |acc, (x, y)| acc | std::hint::black_box(x ^ y));
    diff == 0
}

/// Refuse commands while replaying: the vessels on screen are a recording.
fn live(state: &AppState) -> Result<(), ApiError> {
    if state.station.is_replay() {
        Err(ApiError::Conflict(
            "this station replays a recording: there is no vessel to command".into(),
        ))
    } else {
        Ok(())
    }
}

/// A vessel a command may go to: the station is live and knows it.
fn commandable(state: &AppState, id: &str) -> Result<VesselId, ApiError> {
    live(state)?;
    known_vessel(state, id)
}

fn known_vessel(state: &AppState, id: &str) -> Result<VesselId, ApiError> {
    let vid = VesselId::new(id).map_err(|_| ApiError::UnknownVessel(id.to_owned()))?;
    if state.station.registry().get(&vid).is_some() {
        Ok(vid)
    } else {
        Err(ApiError::UnknownVessel(id.to_owned()))
    }
}

fn outcome(id: VesselId, command: &str, o: Option<CommandOutcome>) -> Result<Response, ApiError> {
    match o {
        None => Err(ApiError::UnknownVessel(id.to_string())),
        Some(CommandOutcome::Acked) => Ok(axum::Json(
            json!({"status": "acked", "vessel": id, "command": command}),
        )
        .into_response()),
        Some(CommandOutcome::Refused(reason)) => Err(ApiError::Refused { vessel: id, reason }),
        Some(CommandOutcome::TimedOut) => Err(ApiError::Timeout(id)),
    }
}

fn fleet_json(station: &Station) -> serde_json::Value {
    let now = station.now_ns();
    let replay = station.replay_status();
    let reg = station.registry();
    let mut fleet = json!({
        "station": station.name(),
        "now_ns": now,
        "epoch": reg.epoch(),
        "origin": reg.origin().map(GeodeticPosition::from),
        "vessels": reg.summaries(now),
        "strays": reg.strays(),
    });
    if let Some(r) = replay {
        fleet["replay"] = json!(r);
    }
    fleet
}

async fn fleet(State(state): State<AppState>) -> impl IntoResponse {
    axum::Json(fleet_json(&state.station))
}

async fn vessel(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let vid = known_vessel(&state, &id)?;
    let summary = state
        .station
        .registry()
        .summary(&vid, state.station.now_ns());
    Ok(axum::Json(summary).into_response())
}

/// Tile side of a map snapshot, cells (the vessel's own tiles).
const MAP_SNAPSHOT_TILE: u32 = 32;

/// `GET /api/vessels/{id}/map`: everything the station knows of the vessel's occupancy grid,
/// as one `MapUpdate` body with `full` set (404 before the first update).
async fn vessel_map(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let vid = known_vessel(&state, &id)?;
    let snapshot = state
        .station
        .registry()
        .get(&vid)
        .and_then(|r| r.map.as_ref().map(|m| m.snapshot(MAP_SNAPSHOT_TILE)));
    match snapshot {
        Some(s) => Ok(axum::Json(s).into_response()),
        None => Err(ApiError::NotFound(format!("no map from {vid} yet"))),
    }
}

/// `GET /api/vessels/{id}/task`: the simulator's referee's last task score for the vessel
/// (`fleet/{id}/task`; 404 before one arrives, and always for a real vessel).
async fn vessel_task(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let vid = known_vessel(&state, &id)?;
    let raw = state
        .station
        .registry()
        .get(&vid)
        .and_then(|r| r.topics.get("task").map(|t| t.raw.clone()));
    let raw = raw.ok_or_else(|| ApiError::NotFound(format!("no task score from {vid} yet")))?;
    // Stored only after it decoded as a `TaskScore` envelope.
    let envelope = shared::codec::decode::<shared::mission::TaskScore>(raw.as_bytes())
        .map_err(|e| ApiError::NotFound(format!("task score of {vid}: {e}")))?;
    Ok(axum::Json(envelope.body).into_response())
}

async fn arm(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    authorize(&state, &headers)?;
    let vid = commandable(&state, &id)?;
    let o = state.station.arm(&vid).await.map_err(ApiError::Internal)?;
    outcome(vid, "arm", o)
}

async fn estop(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let vid = commandable(&state, &id)?;
    let o = state
        .station
        .estop(&vid)
        .await
        .map_err(ApiError::Internal)?;
    outcome(vid, "estop", o)
}

/// `GET /api/recording`: whether a recording runs, its file and messages so far.
async fn recording_status(State(state): State<AppState>) -> Response {
    axum::Json(state.station.recorder().status()).into_response()
}

fn recorder_error(e: RecorderError) -> ApiError {
    match e {
        RecorderError::AlreadyRecording(_) | RecorderError::NotRecording => {
            ApiError::Conflict(e.to_string())
        }
        RecorderError::Io(e) => ApiError::Internal(e),
    }
}

/// `POST /api/recording/start` (operator): start recording everything the station sees;
/// `{"file"}`, or 409 if a recording runs.
async fn recording_start(
    State(state): State<AppState>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    authorize(&state, &headers)?;
    live(&state)?;
    let station = state.station.clone();
    let file = tokio::task::spawn_blocking(move || station.recorder().start())
        .await
        .map_err(|e| ApiError::Internal(e.into()))?
        .map_err(recorder_error)?;
    Ok(axum::Json(json!({ "file": file })).into_response())
}

/// `POST /api/recording/stop` (operator): finish the recording; `{"file","messages"}`, or
/// 409 if none runs.
async fn recording_stop(
    State(state): State<AppState>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    authorize(&state, &headers)?;
    let station = state.station.clone();
    let (file, stats) = tokio::task::spawn_blocking(move || station.recorder().stop())
        .await
        .map_err(|e| ApiError::Internal(e.into()))?
        .map_err(recorder_error)?;
    Ok(axum::Json(json!({ "file": file, "messages": stats.messages })).into_response())
}

/// `GET /api/recordings`: every recording with its size and, once complete, its message count
/// and duration.
async fn recordings(State(state): State<AppState>) -> Result<Response, ApiError> {
    let station = state.station.clone();
    let list = tokio::task::spawn_blocking(move || station.recorder().list())
        .await
        .map_err(|e| ApiError::Internal(e.into()))?
        .map_err(ApiError::Internal)?;
    Ok(axum::Json(json!({ "recordings": list })).into_response())
}

/// `GET /api/recordings/{file}`: download one recording, streamed from disk.
async fn recording_file(
    State(state): State<AppState>,
    Path(file): Path<String>,
) -> Result<Response, ApiError> {
    let path = state
        .station
        .recorder()
        .path_of(&file)
        .ok_or_else(|| ApiError::NotFound(format!("no recording {file:?}")))?;
    let f = tokio::fs::File::open(&path)
        .await
        .map_err(|e| ApiError::Internal(e.into()))?;
    let len = f
        .metadata()
        .await
        .map_err(|e| ApiError::Internal(e.into()))?
        .len();
    let body = axum::body::Body::from_stream(tokio_util::io::ReaderStream::new(f));
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_owned()),
            (header::CONTENT_LENGTH, len.to_string()),
            (
                header::CONTENT_DISPOSITION,
                format!("attachment; filename=\"{file}\""),
            ),
        ],
        body,
    )
        .into_response())
}

/// `GET /api/replay`: the replay's file, span, time, speed and whether it plays; 404 when
/// the station is live.
async fn replay_status(State(state): State<AppState>) -> Result<Response, ApiError> {
    let status = state
        .station
        .replay_status()
        .ok_or_else(|| ApiError::NotFound("this station is live, not replaying".into()))?;
    Ok(axum::Json(status).into_response())
}

/// `POST /api/replay` with any of `{"play": bool, "seek_ns": t, "speed": x}`: the new
/// status, 400 with the reason (and nothing changed) for a time outside the recording or a
/// speed outside 0.1-20, 404 when live. Anyone watching may steer a replay.
async fn replay_control(State(state): State<AppState>, body: Bytes) -> Result<Response, ApiError> {
    let request: crate::station::ReplayRequest = serde_json::from_slice(&body)
        .map_err(|e| ApiError::BadRequest(format!("a replay request: {e}")))?;
    match state.station.control_replay(&request) {
        None => Err(ApiError::NotFound(
            "this station is live, not replaying".into(),
        )),
        Some(Err(e)) => Err(ApiError::BadRequest(e.to_string())),
        Some(Ok(status)) => Ok(axum::Json(status).into_response()),
    }
}

async fn estop_all(State(state): State<AppState>) -> Result<Response, ApiError> {
    live(&state)?;
    let ids: Vec<VesselId> = state.station.registry().ids().cloned().collect();
    let results = futures::future::join_all(ids.iter().map(|id| state.station.estop(id))).await;
    let mut vessels = serde_json::Map::new();
    let mut all_acked = true;
    for (id, r) in ids.iter().zip(results) {
        let text = match r.map_err(ApiError::Internal)? {
            Some(CommandOutcome::Acked) => "acked".to_owned(),
            Some(CommandOutcome::Refused(reason)) => {
                all_acked = false;
                format!("refused: {reason}")
            }
            Some(CommandOutcome::TimedOut) | None => {
                all_acked = false;
                "no answer (its heartbeat carries the kill flag)".to_owned()
            }
        };
        vessels.insert(id.to_string(), json!(text));
    }
    let status = if all_acked {
        StatusCode::OK
    } else {
        StatusCode::GATEWAY_TIMEOUT
    };
    Ok((
        status,
        axum::Json(json!({"status": if all_acked {"acked"} else {"partial"}, "vessels": vessels})),
    )
        .into_response())
}

/// `POST /api/vessels/{id}/remote` body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RemoteRequest {
    thrusters: Vec<ThrusterSetpoint>,
}

async fn remote(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Response, ApiError> {
    authorize(&state, &headers)?;
    let vid = commandable(&state, &id)?;
    let req: RemoteRequest = serde_json::from_slice(&body).map_err(|e| {
        ApiError::BadRequest(format!(
            "expected {{\"thrusters\":[{{\"force_n\",\"angle_rad\"}},...]}}: {e}"
        ))
    })?;
    if req.thrusters.len() != 2 {
        return Err(ApiError::BadRequest(format!(
            "expected 2 thrusters (left, right), got {}",
            req.thrusters.len()
        )));
    }
    let o = state
        .station
        .command(
            &vid,
            Command::Remote {
                thrusters: req.thrusters,
            },
        )
        .await
        .map_err(ApiError::Internal)?;
    outcome(vid, "remote", Some(o))
}

/// Check a mission against what the station knows of the vessel: its datum (to resolve
/// geodetic waypoints), its position and its geofence (from its last mission status). The
/// vessel checks again; this gives the operator a 400 with a reason without a round trip.
fn check_mission(state: &AppState, id: &VesselId, spec: &MissionSpec) -> Result<(), ApiError> {
    let reg = state.station.registry();
    let Some(record) = reg.get(id) else {
        return Err(ApiError::UnknownVessel(id.to_string()));
    };
    let Some(health) = &record.health else {
        // Nothing known of its frame yet: the vessel decides alone.
        return Ok(());
    };
    let frame = LocalNed::new(Geodetic::from(health.body.datum));
    let waypoints = match spec {
        MissionSpec::Waypoints { waypoints } => resolve_waypoints(waypoints, &frame),
        MissionSpec::StationKeep {
            position: Some(position),
        } => position.to_local(0, &frame).map(|w| vec![w]),
        MissionSpec::StationKeep { position: None }
        | MissionSpec::ReturnHome
        | MissionSpec::FindPinger
        | MissionSpec::ScanCode
        | MissionSpec::Abort
        | MissionSpec::Pause
        | MissionSpec::Resume => return Ok(()),
        MissionSpec::Dock { colour, .. } | MissionSpec::Course { colour, .. } => {
            return shared::mission::check_dock_colour(*colour)
                .map_err(|e| ApiError::BadRequest(e.to_string()));
        }
        MissionSpec::Gates { gates } => {
            return shared::mission::check_gate_count(*gates)
                .map_err(|e| ApiError::BadRequest(e.to_string()));
        }
    }
    .map_err(|e| ApiError::BadRequest(e.to_string()))?;
    if let (Some(mission), Some(vessel_state)) = (&record.mission, &record.state) {
        let here = NorthEast {
            north_m: vessel_state.body.north_m,
            east_m: vessel_state.body.east_m,
        };
        mission
            .body
            .geofence
            .check_route(here, &waypoints)
            .map_err(|e| ApiError::BadRequest(e.to_string()))?;
    }
    Ok(())
}

async fn mission(
    State(state): State<AppState>,
    Path(id): Path<String>,
    headers: HeaderMap,
    body: Bytes,
) -> Result<Response, ApiError> {
    authorize(&state, &headers)?;
    let vid = commandable(&state, &id)?;
    let spec: MissionSpec = serde_json::from_slice(&body).map_err(|e| {
        ApiError::BadRequest(format!(
            "expected {{\"type\":\"waypoints\",\"waypoints\":[{{\"north_m\",\"east_m\"}} or \
             {{\"lat_deg\",\"lon_deg\"}}, each with an optional \"yaw_rad\"]}}, \
             {{\"type\":\"station_keep\"[,\"position\":{{...}}]}}, {{\"type\":\"return_home\"}} \
             or {{\"type\":\"abort\"}}: {e}"
        ))
    })?;
    check_mission(&state, &vid, &spec)?;
    let o = state
        .station
        .command(&vid, Command::Mission { mission: spec })
        .await
        .map_err(ApiError::Internal)?;
    outcome(vid, "mission", Some(o))
}

async fn ws(State(state): State<AppState>, upgrade: WebSocketUpgrade) -> Response {
    upgrade.on_upgrade(move |socket| stream_to_browser(state.station, socket))
}

/// How often the fleet summary goes to each browser.
const FLEET_SUMMARY_PERIOD: Duration = Duration::from_millis(500);

/// Send one browser the latest message per vessel and topic as they change, and a fleet
/// summary twice a second. A slow browser gets the newest data when it is ready for more,
/// never a backlog: entries are read from the registry at send time, not queued.
async fn stream_to_browser(station: Arc<Station>, socket: WebSocket) {
    let (mut tx, mut rx) = socket.split();
    let mut changes = station.subscribe_changes();
    let mut sent_version = 0u64;
    let mut epoch = station.registry().epoch();
    let mut summary = tokio::time::interval(FLEET_SUMMARY_PERIOD);
    summary.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    loop {
        tokio::select! {
            changed = changes.changed() => {
                if changed.is_err() {
                    break;
                }
                let (entries, now_epoch) = {
                    let reg = station.registry();
                    (reg.changed_since(sent_version), reg.epoch())
                };
                // The registry started over (a replay sought backwards): the browser drops
                // what it built (trails, maps) before the new entries.
                if now_epoch != epoch {
                    epoch = now_epoch;
                    let frame = format!(r#"{{"type":"reset","epoch":{epoch}}}"#);
                    if tx.send(Message::Text(frame.into())).await.is_err() {
                        return;
                    }
                }
                for (id, topic, entry) in entries {
                    sent_version = sent_version.max(entry.version);
                    let frame = format!(
                        r#"{{"type":"telemetry","vessel":"{id}","topic":"{topic}","received_ns":{},"msg":{}}}"#,
                        entry.received_ns, entry.raw
                    );
                    if tx.send(Message::Text(frame.into())).await.is_err() {
                        return;
                    }
                }
            }
            _ = summary.tick() => {
                let mut frame = fleet_json(&station);
                frame["type"] = json!("fleet");
                if tx.send(Message::Text(frame.to_string().into())).await.is_err() {
                    return;
                }
            }
            incoming = rx.next() => {
                match incoming {
                    Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                    Some(Ok(_)) => {}
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::constant_time_eq;

    #[test]
    fn token_comparison() {
        assert!(constant_time_eq(b"abc", b"abc"));
        assert!(!constant_time_eq(b"abc", b"abd"));
        assert!(!constant_time_eq(b"abc", b"abcd"));
        assert!(!constant_time_eq(b"", b"a"));
        assert!(constant_time_eq(b"", b""));
        let token = "0123456789abcdef0123456789abcdef";
        assert!(constant_time_eq(token.as_bytes(), token.as_bytes()));
        assert!(!constant_time_eq(&token.as_bytes()[..31], token.as_bytes()));
    }
}
