package com.kuka.roboticsAPI.sensorModel;

/** Stub: KST: {@code _lbr.getExternalTorque().getTorqueValues()}. */
public class TorqueSensorData {
    public double[] getTorqueValues() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
