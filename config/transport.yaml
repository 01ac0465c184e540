# Transport defaults shared by every process. Each can be overridden:
# LCM by the LCM_DEFAULT_URL environment variable or --lcm-url; CAN by
# python-can's own configuration (can.rc, CAN_INTERFACE/CAN_CHANNEL/CAN_BITRATE)
# or --can-interface/--can-channel/--can-bitrate.
lcm_url: "udpm://239.255.76.67:7667?ttl=0&recv_buf_size=2097152"
can:
  interface: udp_multicast
  channel: 239.74.163.2      # IPv4 group; the IPv6 default fails on a loopback-only namespace
  bitrate: 1000000
channels:
  features: VISION_FEATURES
  command: ARM_COMMAND
  status: ARM_STATUS
  status_age: ARM_STATUS_AGE
  target: TARGET
  truth: SIM_TRUTH
  sim_lag: SIM_LAG
  machine_stall: MACHINE_STALL
  controller_status: CONTROLLER_STATUS
  process_status: PROCESS_STATUS
  can_traffic: CAN_TRAFFIC
  bridge_request: ARM_BRIDGE_REQUEST
