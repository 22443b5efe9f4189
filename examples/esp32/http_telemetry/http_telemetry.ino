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
//
// Receiving commands (goal, cancel, gains set on the page): after its first sample the robot says what it
// accepts (PUT /api/robots/<ROBOT_ID>/capabilities {"accepts": ["goal", "cancel", "gains"]}); a task on the
// other core then long-polls
//     GET /api/robots/<ROBOT_ID>/commands?wait_s=25&after=<largest seq handled>
// which answers as soon as a command is queued (or after 25 s with none), and acknowledges each one with
//     POST /api/robots/<ROBOT_ID>/commands/<command_id>/ack   {"accepted": true}  or  {"accepted": false, "reason": "..."}
// The page shows each command as pending, delivered, then acknowledged (or refused with the reason); one
// not acknowledged within ABHSMC_COMMAND_TTL_S (60 s) expires and must not be carried out.
// Needs the ArduinoJson library (v6 or v7) to read the commands.
//
// The robot's map (optional, UPLOAD_MAP): once, after its first sample, the sketch sends the small map drawn
// in MAP_ROWS below as an OccupancyGrid body to
//     PUT /api/robots/<ROBOT_ID>/map   {"info":{"resolution":..,"width":..,"height":..,"origin":{..}},"data":[..]}
// so the page draws the trail on it; it tries again with the next sample until the service stored it (or
// refused it for good: a 422 names the field). The same map and JSON as firmware/esp32/abhsmc_esp32 (map_upload.cpp), whose
// host build the tests run against a live service.

#include <WiFi.h>
#include <HTTPClient.h>
#include <ArduinoJson.h>

const char *WIFI_SSID = "your-ssid";
const char *WIFI_PASSWORD = "your-password";
const char *SERVICE_HOST = "192.168.1.10";  // the machine running `abhsmc serve --host 0.0.0.0`
const uint16_t SERVICE_PORT = 8000;
const char *ROBOT_ID = "esp32-1";           // letters, digits, '_' and '-', at most 64
const char *INGEST_TOKEN = "paste-ABHSMC_INGEST_TOKEN-here";
const bool UPLOAD_MAP = true;               // false: no map (or attach one from the page's map panel)

// The map, as seen from above, the TOP row (largest y) first: '#' occupied, '.' free, '?' unknown. A 6 m x 4 m
// room of 0.2 m cells whose lower-left corner is at (-0.4, -0.4) m: the robot starts 0.4 m in from it.
const float MAP_RESOLUTION_M = 0.2f;        // [m/cell]
const float MAP_ORIGIN_X_M = -0.4f, MAP_ORIGIN_Y_M = -0.4f, MAP_ORIGIN_THETA_RAD = 0.0f;
const char *const MAP_ROWS[] = {
    "##############################",
    "#............................#",
    "#.....................??????.#",
    "#.....................??????.#",
    "#.....................??????.#",
    "#.....####...................#",
    "#.....####...................#",
    "#.....####...................#",
    "#.....####........#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "#.................#..........#",
    "##############################",
};
const int MAP_HEIGHT = sizeof(MAP_ROWS) / sizeof(MAP_ROWS[0]);
volatile bool mapSent = false;

HTTPClient http;
String url;
String base;           // http://host:port/api/robots/<id>
volatile bool declared = false;

// What the robot does with a command; return false (and set reason) to refuse it.
bool setGoal(float x_m, float y_m, bool hasTheta, float theta_rad, String &reason) {
  Serial.printf("goal (%.3f, %.3f)%s\n", x_m, y_m, hasTheta ? " with heading" : "");
  return true;  // hand it to the navigator here
}
bool cancelGoal(String &reason) { Serial.println("cancel"); return true; }
bool setGains(JsonObjectConst values, String &reason) {
  for (JsonPairConst kv : values) {
    Serial.printf("gain %s = %f\n", kv.key().c_str(), kv.value().as<float>());
  }
  return true;
}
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

// Say once what this robot accepts besides telemetry (after its first sample: the robot must be known).
bool declareCapabilities() {
  HTTPClient h;
  h.begin(base + "/capabilities");
  h.addHeader("Authorization", String("Bearer ") + INGEST_TOKEN);
  int code = h.PUT("{\"accepts\":[\"goal\",\"cancel\",\"gains\"]}");
  h.end();
  return code == 200;
}

// The OccupancyGrid JSON of MAP_ROWS: cells row-major from the LOWER-left (the last text row first).
String mapJson() {
  const int width = strlen(MAP_ROWS[0]);
  char head[200];
  snprintf(head, sizeof(head),
           "{\"info\":{\"resolution\":%.9g,\"width\":%d,\"height\":%d,"
           "\"origin\":{\"x\":%.9g,\"y\":%.9g,\"theta\":%.9g}},\"data\":[",
           MAP_RESOLUTION_M, width, MAP_HEIGHT, MAP_ORIGIN_X_M, MAP_ORIGIN_Y_M, MAP_ORIGIN_THETA_RAD);
  String body = head;
  body.reserve(body.length() + 4 * width * MAP_HEIGHT + 2);
  for (int r = MAP_HEIGHT - 1; r >= 0; r--) {
    for (int c = 0; c < width; c++) {
      char ch = MAP_ROWS[r][c];
      if (r != MAP_HEIGHT - 1 || c != 0) {
        body += ',';
      }
      body += ch == '#' ? "100" : ch == '.' ? "0" : "-1";
    }
  }
  body += "]}";
  return body;
}

// Send the map; true once the service stored it (a 4xx other than 401/429 will not change on a retry: given up).
bool uploadMap() {
  HTTPClient h;
  h.begin(base + "/map");
  h.addHeader("Authorization", String("Bearer ") + INGEST_TOKEN);
  int code = h.PUT(mapJson());
  if (code != 200) {
    Serial.printf("map: %d %s\n", code, h.getString().c_str());
  }
  h.end();
  return code == 200 || (code >= 400 && code < 500 && code != 401 && code != 429);
}

void ack(const char *commandId, bool accepted, const String &reason) {
  HTTPClient h;
  h.begin(base + "/commands/" + commandId + "/ack");
  h.addHeader("Authorization", String("Bearer ") + INGEST_TOKEN);
  String body = accepted ? String("{\"accepted\":true}")
                         : String("{\"accepted\":false,\"reason\":\"") + reason + "\"}";
  int code = h.POST(body);
  if (code != 200) {  // 409: it expired meanwhile (do not carry it out), 404: unknown id
    Serial.printf("ack %s: %d %s\n", commandId, code, h.getString().c_str());
  }
  h.end();
}

// The receiving side: long-poll, carry out, acknowledge. Runs as its own task so telemetry keeps flowing.
void commandTask(void *) {
  uint64_t after = 0;  // 0 after a restart: every unfinished command comes again
  HTTPClient h;
  for (;;) {
    if (!declared || WiFi.status() != WL_CONNECTED) {
      vTaskDelay(pdMS_TO_TICKS(500));
      continue;
    }
    h.setTimeout(30000);  // longer than wait_s
    h.begin(base + "/commands?wait_s=25&after=" + String((unsigned long long)after));
    h.addHeader("Authorization", String("Bearer ") + INGEST_TOKEN);
    int code = h.GET();
    if (code != 200) {  // 401 wrong token, 404 robot not known yet, 429 too many polls
      Serial.printf("commands: %d\n", code);
      h.end();
      vTaskDelay(pdMS_TO_TICKS(2000));
      continue;
    }
    JsonDocument doc;  // ArduinoJson 7 (v6: DynamicJsonDocument doc(8192);)
    DeserializationError err = deserializeJson(doc, h.getString());
    h.end();
    if (err) {
      continue;
    }
    after = doc["after"].as<uint64_t>();
    for (JsonObjectConst cmd : doc["commands"].as<JsonArrayConst>()) {
      const char *id = cmd["command_id"];
      const char *kind = cmd["kind"];
      JsonObjectConst p = cmd["payload"];
      String reason;
      bool ok;
      if (strcmp(kind, "goal") == 0) {
        ok = setGoal(p["x_m"], p["y_m"], !p["theta_rad"].isNull(), p["theta_rad"] | 0.0f, reason);
      } else if (strcmp(kind, "cancel") == 0) {
        ok = cancelGoal(reason);
      } else if (strcmp(kind, "gains") == 0) {
        ok = setGains(p["values"], reason);
      } else {
        ok = false;
        reason = String("this robot does not take ") + kind;
      }
      ack(id, ok, reason);
    }
  }
}

void setup() {
  Serial.begin(115200);
  WiFi.begin(WIFI_SSID, WIFI_PASSWORD);
  while (WiFi.status() != WL_CONNECTED) {
    delay(250);
  }
  base = String("http://") + SERVICE_HOST + ":" + SERVICE_PORT + "/api/robots/" + ROBOT_ID;
  url = base + "/telemetry";
  Serial.printf("posting to %s\n", url.c_str());
  xTaskCreatePinnedToCore(commandTask, "commands", 8192, nullptr, 1, nullptr, 0);
}

void loop() {
  static uint32_t cycle = 0;
  String s = sampleJson();
  if (WiFi.status() == WL_CONNECTED && post(s)) {
    if (!declared) {
      declared = declareCapabilities();
    }
    if (UPLOAD_MAP && !mapSent) {
      mapSent = uploadMap();
    }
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
