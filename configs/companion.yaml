# a2cpid_mav on a real vehicle: a Raspberry Pi class companion on the flight controller's TELEM2 serial
# port (ArduPilot: SERIAL2_PROTOCOL 2 = MAVLink 2, SERIAL2_BAUD 921). Only the keys that differ from
# configs/default.yaml are given. Check it with: a2cpid-mav config check configs/companion.yaml
control:
  rate_hz: 100.0          # [Hz] the flight controller streams ATTITUDE and LOCAL_POSITION_NED at this rate
  mode: rates             # SET_ATTITUDE_TARGET body rates + thrust: ArduPilot GUIDED_NOGPS, PX4 OFFBOARD
link:
  connect: /dev/serial0,921600   # TELEM2 on the Pi's UART (pyserial must be installed)
  heartbeat_wait_s: 30.0  # [s] the flight controller may still be booting
flight:
  vehicle_mode: GUIDED_NOGPS
  take_control: false     # the pilot selects GUIDED_NOGPS on the transmitter when ready
  arm: false              # the pilot arms; the daemon never arms a real vehicle by itself
  handback_mode: ALT_HOLD # on an abnormality the pilot gets the vehicle back in ALT_HOLD
vehicle:
  mass_kg: 1.45           # [kg] weigh your vehicle with its battery
  thrust_full_scale_n: 36.0  # [N] total thrust at full throttle (motor data sheet or a thrust stand)
  read_full_scales: false
reference:
  kind: hover             # hold where control was taken, 1.5 m above the take-off point
  altitude_m: 1.5
safety:
  max_attitude_error_rad: 0.35  # [rad] about 20 deg
persistence:
  save_interval_s: 30.0
