package com.kuka.connectivity.motionModel.directServo;

import com.kuka.roboticsAPI.deviceModel.JointPosition;
import com.kuka.roboticsAPI.motionModel.IMotion;

/** Stub: KST directServoStartJoints / the Cartesian DirectServo. */
public class DirectServo implements IMotion {
    public DirectServo(JointPosition start) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public DirectServo setMinimumTrajectoryExecutionTime(double s) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public IDirectServoRuntime getRuntime() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
