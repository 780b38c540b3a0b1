package com.kuka.roboticsAPI.deviceModel;

import com.kuka.roboticsAPI.geometricModel.Frame;
import com.kuka.roboticsAPI.geometricModel.ObjectFrame;
import com.kuka.roboticsAPI.motionModel.IMotion;
import com.kuka.roboticsAPI.motionModel.IMotionContainer;
import com.kuka.roboticsAPI.sensorModel.ForceSensorData;
import com.kuka.roboticsAPI.sensorModel.TorqueSensorData;

/** Stub: the LBR iiwa; every method as the KST server calls it. */
public class LBR {
    public int getJointCount() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public JointPosition getCurrentJointPosition() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public Frame getCurrentCartesianPosition(ObjectFrame frame) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public TorqueSensorData getExternalTorque() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public TorqueSensorData getMeasuredTorque() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** At {@code frame}, in its orientation (KST StateVariablesOfRobot). */
    public ForceSensorData getExternalForceTorque(ObjectFrame frame) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** At {@code frame}, in {@code orientation}'s orientation (KST PreciseHandGuiding: flange, world root). */
    public ForceSensorData getExternalForceTorque(ObjectFrame frame, ObjectFrame orientation) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public ObjectFrame getFlange() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** KST: {@code _lbr.move(ptp(...))} (blocking). */
    public IMotionContainer move(IMotion motion) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** KST: {@code _lbr.moveAsync(aDirectServoMotion)}; [verify] that it returns the IMotionContainer. */
    public IMotionContainer moveAsync(IMotion motion) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
