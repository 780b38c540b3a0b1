package com.kuka.roboticsAPI.motionModel.controlModeModel;

/** Stub: a control mode (KST: runSmartServoMotion(final IMotionControlMode controlMode)). */
public interface IMotionControlMode {
}
