// ESP32 -> abhsmc telemetry service, plain HTTP JSON POST (Arduino core's HTTPClient).
//
// This sketch posts values it computes itself (an ESP32-only robot). In the paper's robot the Arduino
// Mega 2560 runs the law and hands its telemetry to the ESP32 over I2C; that ESP32 runs
// firmware/esp32/abhsmc_esp32 instead (docs/esp32.md).
//
// Posts one telemetry sample every 100 ms to
//     POST http://<SERVICE_HOST>:<SERVICE_PORT>/api/robots/<ROBOT_ID>/telemetry
// with the ingest token as "Authorization: Bearer <token>". The body uses the short aliases
// (t, v, vr, w, wr, ex, ey, etheta, dist); see docs/esp32.md for the full field list.
// Every 10th cycle it sends a batch (a JSON array) of the samples buffered since the last batch
// instead, which is how to ride out a short Wi-Fi drop without losing samples.
//
// The service answers 200 {"stored": n, ...} only after the rows are committed, so a sample is
// safe once you see 200; on 422 the body names the field that was refused (nothing stored).

#include <WiFi.h>
#include <HTTPClient.h>

const char *WIFI_SSID = "your-ssid";
const char *WIFI_PASSWORD = "your-password";
const char *SERVICE_HOST = "192.168.1.10";  // the machine running `abhsmc serve --host 0.0.0.0`
const uint16_t SERVICE_PORT = 8000;
const char *ROBOT_ID = "esp32-1";           // letters, digits, '_' and '-', at most 64
const char *INGEST_TOKEN = "paste-ABHSMC_INGEST_TOKEN-here";

HTTPClient http;
String url;
String pending = "";   // samples not yet acknowledged, as comma-separated JSON objects
int pendingCount = 0;

// Replace with your robot's estimates (odometry, reference generator, controller errors).
float v_mps() { return 0.20f; }
float vr_mps() { return 0.21f; }
float w_radps() { return 0.05f; }
float wr_radps() { return 0.04f; }
float ex_m() { return 0.010f; }
float ey_m() { return -0.004f; }
float etheta_rad() { return 0.002f; }
float dist_m() { return 3.5f; }

String sampleJson() {
  // t: robot time [s] (required); the other fields are optional.
  char buf[256];
  snprintf(buf, sizeof(buf),
           "{\"t\":%.3f,\"v\":%.4f,\"vr\":%.4f,\"w\":%.4f,\"wr\":%.4f,"
           "\"ex\":%.4f,\"ey\":%.4f,\"etheta\":%.4f,\"dist\":%.3f}",
           millis() / 1000.0, v_mps(), vr_mps(), w_radps(), wr_radps(),
           ex_m(), ey_m(), etheta_rad(), dist_m());
  return String(buf);
}

bool post(const String &body) {
  http.setReuse(true);                 // keep the TCP connection open between posts (keep-alive)
  http.begin(url);
  http.addHeader("Authorization", String("Bearer ") + INGEST_TOKEN);
  // No Content-Type header is needed: the service parses the body as JSON regardless.
  int code = http.POST(body);
  if (code != 200) {
    Serial.printf("POST failed: %d %s\n", code, http.getString().c_str());
    http.end();
    return false;
  }
  http.end();
  return true;
}

void setup() {
  Serial.begin(115200);
  WiFi.begin(WIFI_SSID, WIFI_PASSWORD);
  while (WiFi.status() != WL_CONNECTED) {
    delay(250);
  }
  url = String("http://") + SERVICE_HOST + ":" + SERVICE_PORT + "/api/robots/" + ROBOT_ID + "/telemetry";
  Serial.printf("posting to %s\n", url.c_str());
}

void loop() {
  static uint32_t cycle = 0;
  String s = sampleJson();
  if (WiFi.status() == WL_CONNECTED && post(s)) {
    if (pendingCount > 0 && ++cycle % 10 == 0) {
      // resend what failed earlier as one batch (all or nothing on the server)
      if (post("[" + pending + "]")) {
        pending = "";
        pendingCount = 0;
      }
    }
  } else if (pendingCount < 200) {  // keep at most 200 samples (~20 s) while offline
    if (pendingCount > 0) {
      pending += ",";
    }
    pending += s;
    pendingCount++;
  }
  delay(100);
}
