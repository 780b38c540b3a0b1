package com.kuka.roboticsAPI.sensorModel;

import com.kuka.roboticsAPI.geometricModel.math.Vector;

/** Stub: KST: {@code getForce()}, {@code getTorque()}. */
public class ForceSensorData {
    public Vector getForce() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public Vector getTorque() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
