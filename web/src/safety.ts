// Safety state names for the readout and the CSV (the proto's SafetyState numbers).
import { SafetyState } from "./gen/tworotor/v1/common_pb";

export function safetyName(s: number): string {
  switch (s) {
    case SafetyState.DISARMED:
      return "Disarmed";
    case SafetyState.ARMED:
      return "Armed";
    case SafetyState.MOTOR_TEST:
      return "Motor test";
    case SafetyState.ESTOP:
      return "Emergency stop";
    default:
      return "Unknown";
  }
}

/** The Safety state readout: the state, and the latched cause when there is one. */
export function safetyText(s: number, latchedCause: string): string {
  const name = safetyName(s);
  return latchedCause ? `${name} (latched: ${latchedCause})` : name;
}
