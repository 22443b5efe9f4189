// abhsmc_esp32 - the ESP32 of the paper's robot: I2C slave of the Arduino Mega 2560, which runs the
// control law and writes its telemetry frames here (firmware/common/abhsmc_i2c_frame.h); this board
// validates them and posts the samples over WiFi to the abhsmc service (docs/esp32.md).
//
// Build: arduino-cli compile --fqbn esp32:esp32:esp32 --library firmware/common firmware/esp32/abhsmc_esp32
// All the logic is in telemetry_link.cpp and map_upload.cpp (portable; the tests run them on the host
// against a live service); board_esp32.cpp is the thin layer over Wire, WiFi and HTTPClient.
// With UPLOAD_MAP the sketch sends its map (example_map.h: replace it with your robot's surroundings) to
// PUT /api/robots/<ROBOT_ID>/map at start-up, so the page draws the trail on it.

#include <WiFi.h>

#include "abhsmc_i2c_frame.h"
#include "board_esp32.h"
#include "example_map.h"
#include "map_upload.h"
#include "telemetry_link.h"

// ---- set these for your network and service
const char *WIFI_SSID = "your-ssid";
const char *WIFI_PASSWORD = "your-password";
const char *SERVICE_HOST = "192.168.1.10";  // the machine running `abhsmc serve --host 0.0.0.0`
const uint16_t SERVICE_PORT = 8000;
const char *ROBOT_ID = "esp32-1";           // letters, digits, '_' and '-', at most 64
const char *INGEST_TOKEN = "paste-ABHSMC_INGEST_TOKEN-here";
const abhsmc::Api API = abhsmc::Api::Rest;  // or abhsmc::Api::Firebase (POST /robots/<id>/telemetry.json)
const int I2C_SDA_PIN = 21;                 // ESP32 DevKit defaults; through a level shifter to the Mega's 20/21
const int I2C_SCL_PIN = 22;
const bool UPLOAD_MAP = true;               // send example_map.h once at start-up (false: the page attaches one)

abhsmc::Esp32Board board(SERVICE_HOST, SERVICE_PORT, I2C_SDA_PIN, I2C_SCL_PIN);
abhsmc::LinkConfig config;
abhsmc::TelemetryLink *link_ = nullptr;
abhsmc::MapUpload *map_ = nullptr;

void setup() {
  Serial.begin(115200);
  WiFi.mode(WIFI_STA);
  WiFi.setAutoReconnect(true);
  WiFi.begin(WIFI_SSID, WIFI_PASSWORD);
  config.robot_id = ROBOT_ID;
  config.token = INGEST_TOKEN;
  config.api = API;
  static abhsmc::TelemetryLink link(board, config);  // static storage: the FIFO holds 60 s of samples
  link_ = &link;
  if (UPLOAD_MAP) {
    static abhsmc::MapUpload upload(board, ROBOT_ID, INGEST_TOKEN, abhsmc::kExampleMap);
    map_ = &upload;
  }
  if (!link.begin(ABHSMC_I2C_ADDRESS)) {
    Serial.println("I2C slave did not start: check the SDA/SCL pins");
  }
  Serial.printf("I2C slave 0x%02x on SDA %d SCL %d; posting to %s:%u as %s\n", ABHSMC_I2C_ADDRESS, I2C_SDA_PIN,
                I2C_SCL_PIN, SERVICE_HOST, SERVICE_PORT, ROBOT_ID);
}

void loop() {
  if (map_ != nullptr && !map_->done()) {
    map_->poll();  // one try per pass until the service stored it (retried with back-off while it is away)
  }
  link_->poll();  // frames arrive in the Wire thread meanwhile; samples wait in the FIFO while WiFi is down
  delay(2);
}
