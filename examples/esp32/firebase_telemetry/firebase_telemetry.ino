// ESP32 firmware written for Firebase Realtime Database (mobizt Firebase-ESP-Client library),
// pointed at the abhsmc telemetry service instead of Google's servers.
//
// This sketch posts values it computes itself (an ESP32-only robot). In the paper's robot the Arduino
// Mega 2560 runs the law and hands its telemetry to the ESP32 over I2C; that ESP32 runs
// firmware/esp32/abhsmc_esp32 instead (docs/esp32.md).
//
// What changes compared with a Firebase project:
//   * DATABASE_URL is the host of the abhsmc service (through a TLS reverse proxy on port 443,
//     see docs/esp32.md: this library always opens TLS to port 443);
//   * the "database secret" (legacy token) is the service's ingest token (ABHSMC_INGEST_TOKEN);
//     the library sends it as ?auth=<token>, which the service accepts.
// What stays the same: the paths and calls. The service treats
//   * pushes under  /robots/<id>/telemetry   as telemetry samples (one per push), and
//   * writes to     /robots/<id>/state       as a telemetry sample (the merged state after the write),
// and shows both on the dashboard like samples from the zenoh robots. Any other path is stored as a
// plain JSON tree with Firebase's semantics (PUT/PATCH/POST/GET/DELETE, streaming).
//
// Field names: the short aliases (t, v, vr, w, wr, ex, ey, etheta, dist, x, y, theta) or the full
// contract names (t_robot_s, v_mps, ...). "t" (robot time [s]) is required in every sample.
//
// Receiving commands (goal, cancel, gains set on the page): the robot writes what it accepts to
//   /robots/<id>/capabilities   ["goal", "cancel", "gains"]
// and streams /robots/<id>/commands. Each command the page sets arrives there as
//   /robots/<id>/commands/<command_id> = {"command_id", "seq", "kind", "payload", "state", "expires_s", ...}
// (state "pending"; later "acknowledged" or "expired", written by the service), and the robot answers by
// writing  /robots/<id>/commands/<command_id>/ack = {"accepted": true}  or  {"accepted": false, "reason": "..."}.
// The page shows each command as pending, then acknowledged (or refused with the reason), or expired.

#include <Arduino.h>
#include <WiFi.h>
#include <Firebase_ESP_Client.h>

#define WIFI_SSID "your-ssid"
#define WIFI_PASSWORD "your-password"
#define DATABASE_URL "robots.example.lan"          // the reverse proxy in front of `abhsmc serve`
#define INGEST_TOKEN "paste-ABHSMC_INGEST_TOKEN-here"
#define ROBOT_ID "esp32-fb-1"

FirebaseData fbdo;
FirebaseData stream;   // its own connection: the stream stays open
FirebaseAuth auth;
FirebaseConfig config;

// commands seen on the stream, carried out in loop() (a stream callback must not write)
String todo[8];
int todoCount = 0;
String done[16];       // the ids answered lately (the stream repeats a command as its state changes)
int doneNext = 0;

bool answered(const String &id) {
  for (const String &d : done) {
    if (d == id) return true;
  }
  return false;
}

// one command node (the JSON of /robots/<id>/commands/<command_id>) seen on the stream
void seen(const String &id, FirebaseJson &cmd) {
  FirebaseJsonData state;
  cmd.get(state, "state");
  if (!state.success || state.stringValue != "pending" || answered(id) || todoCount >= 8) return;
  for (int i = 0; i < todoCount; i++) {
    if (todo[i] == id) return;
  }
  todo[todoCount++] = id;
}

void onStream(FirebaseStream data) {
  String path = data.dataPath();  // "/" for the first snapshot, "/<command_id>" for one command
  if (data.dataTypeEnum() != fb_esp_rtdb_data_type_json) return;
  FirebaseJson *json = data.to<FirebaseJson *>();
  if (path == "/") {  // the snapshot: every command kept for this robot
    size_t n = json->iteratorBegin();
    String ids[16];
    int k = 0;
    for (size_t i = 0; i < n && k < 16; i++) {
      int type;
      String key, value;
      json->iteratorGet(i, type, key, value);
      if (key.startsWith("c") && type == FirebaseJson::JSON_OBJECT) ids[k++] = key;
    }
    json->iteratorEnd();
    for (int i = 0; i < k; i++) {
      FirebaseJsonData one;
      json->get(one, ids[i]);
      FirebaseJson cmd;
      one.get<FirebaseJson>(cmd);
      seen(ids[i], cmd);
    }
  } else {
    seen(path.substring(1), *json);
  }
}

void onStreamTimeout(bool timeout) {
  if (timeout) Serial.println("command stream timed out, resuming");
}

// carry out one command; false (with reason) refuses it
bool carryOut(const String &kind, FirebaseJson &payload, String &reason) {
  FirebaseJsonData x, y;
  if (kind == "goal") {
    payload.get(x, "x_m");
    payload.get(y, "y_m");
    Serial.printf("goal (%.3f, %.3f)\n", x.to<float>(), y.to<float>());
    return true;  // hand it to the navigator here
  }
  if (kind == "cancel") {
    return true;
  }
  reason = "this robot does not take " + kind;
  return false;
}

void answerCommands() {
  while (todoCount > 0) {
    String id = todo[--todoCount];
    String at = "/robots/" ROBOT_ID "/commands/" + id;
    FirebaseJson cmd, payload, ack;
    FirebaseJsonData kind, p;
    if (!Firebase.RTDB.getJSON(&fbdo, at)) continue;
    cmd = fbdo.to<FirebaseJson>();
    cmd.get(kind, "kind");
    cmd.get(p, "payload");
    if (p.success) p.get<FirebaseJson>(payload);
    String reason;
    bool ok = carryOut(kind.stringValue, payload, reason);
    ack.set("accepted", ok);
    if (!ok) ack.set("reason", reason);
    if (Firebase.RTDB.setJSON(&fbdo, at + "/ack", &ack)) {
      done[doneNext] = id;
      doneNext = (doneNext + 1) % 16;
    } else {
      Serial.printf("ack failed: %s\n", fbdo.errorReason().c_str());
    }
  }
}

void setup() {
  Serial.begin(115200);
  WiFi.begin(WIFI_SSID, WIFI_PASSWORD);
  while (WiFi.status() != WL_CONNECTED) {
    delay(250);
  }
  config.database_url = DATABASE_URL;
  config.signer.tokens.legacy_token = INGEST_TOKEN;  // sent as ?auth=
  Firebase.reconnectWiFi(true);
  Firebase.begin(&config, &auth);
  // the robot must be known before it declares: one sample first, then what it accepts
  FirebaseJson first;
  first.set("t", millis() / 1000.0f);
  Firebase.RTDB.setJSON(&fbdo, "/robots/" ROBOT_ID "/state", &first);
  FirebaseJsonArray accepts;
  accepts.add("goal");
  accepts.add("cancel");
  Firebase.RTDB.setArray(&fbdo, "/robots/" ROBOT_ID "/capabilities", &accepts);
  if (!Firebase.RTDB.beginStream(&stream, "/robots/" ROBOT_ID "/commands")) {
    Serial.printf("command stream: %s\n", stream.errorReason().c_str());
  }
  Firebase.RTDB.setStreamCallback(&stream, onStream, onStreamTimeout);
}

void loop() {
  static uint32_t last = 0;
  if (Firebase.ready()) {
    answerCommands();
  }
  if (!Firebase.ready() || millis() - last < 100) {
    return;
  }
  last = millis();
  float t = millis() / 1000.0f;

  // 1) one sample per push: POST /robots/<id>/telemetry.json -> {"name":"<push id>"}
  FirebaseJson sample;
  sample.set("t", t);
  sample.set("v", 0.20);
  sample.set("vr", 0.21);
  sample.set("w", 0.05);
  sample.set("wr", 0.04);
  sample.set("ex", 0.010);
  sample.set("ey", -0.004);
  sample.set("etheta", 0.002);
  sample.set("dist", 3.5);
  if (!Firebase.RTDB.pushJSON(&fbdo, "/robots/" ROBOT_ID "/telemetry", &sample)) {
    // 401: wrong token; 422: a field was refused (the message names it); 429: too fast
    Serial.printf("push failed: %s\n", fbdo.errorReason().c_str());
  }

  // 2) or keep a "state" node current with PATCH (updateNode); each write is also one sample
  FirebaseJson state;
  state.set("t", t);
  state.set("dist", 3.5);
  if (!Firebase.RTDB.updateNodeSilent(&fbdo, "/robots/" ROBOT_ID "/state", &state)) {  // print=silent -> 204
    Serial.printf("update failed: %s\n", fbdo.errorReason().c_str());
  }
}
