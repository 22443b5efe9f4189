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

#include <Arduino.h>
#include <WiFi.h>
#include <Firebase_ESP_Client.h>

#define WIFI_SSID "your-ssid"
#define WIFI_PASSWORD "your-password"
#define DATABASE_URL "robots.example.lan"          // the reverse proxy in front of `abhsmc serve`
#define INGEST_TOKEN "paste-ABHSMC_INGEST_TOKEN-here"
#define ROBOT_ID "esp32-fb-1"

FirebaseData fbdo;
FirebaseAuth auth;
FirebaseConfig config;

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
}

void loop() {
  static uint32_t last = 0;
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
