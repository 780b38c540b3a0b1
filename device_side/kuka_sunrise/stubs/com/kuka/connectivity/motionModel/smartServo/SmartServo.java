package com.kuka.connectivity.motionModel.smartServo;

import com.kuka.roboticsAPI.deviceModel.JointPosition;
import com.kuka.roboticsAPI.motionModel.IMotion;
import com.kuka.roboticsAPI.motionModel.controlModeModel.IMotionControlMode;

/** Stub: KST SmartServoWithImpedence. */
public class SmartServo implements IMotion {
    public SmartServo(JointPosition start) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public SmartServo setMinimumTrajectoryExecutionTime(double s) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public SmartServo setJointVelocityRel(double v) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public SmartServo setJointAccelerationRel(double a) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** KST: {@code moveAsync(aSmartServoMotion.setMode(controlMode))}. */
    public SmartServo setMode(IMotionControlMode mode) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public ISmartServoRuntime getRuntime() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
