package com.kuka.connectivity.motionModel.smartServo;

import com.kuka.roboticsAPI.deviceModel.JointPosition;
import com.kuka.roboticsAPI.geometricModel.Frame;
import com.kuka.roboticsAPI.motionModel.controlModeModel.IMotionControlMode;

/** Stub: the SmartServo runtime. setDestination(JointPosition), stopMotion, updateWithRealtimeSystem as KST. */
public interface ISmartServoRuntime {
    void setDestination(JointPosition q);

    /** [verify] a Cartesian destination of the moved frame. */
    void setDestination(Frame f);

    /** [verify] new impedance parameters while the motion runs. */
    void changeControlModeSettings(IMotionControlMode mode);

    void updateWithRealtimeSystem();

    void stopMotion();
}
