package com.kuka.connectivity.motionModel.directServo;

import com.kuka.roboticsAPI.deviceModel.JointPosition;
import com.kuka.roboticsAPI.geometricModel.Frame;
import com.kuka.roboticsAPI.geometricModel.ObjectFrame;

/** Stub: the DirectServo runtime, as KST calls it. */
public interface IDirectServoRuntime {
    void setDestination(JointPosition q);

    void setDestination(Frame f);

    Frame getCurrentCartesianDestination(ObjectFrame frame);

    void updateWithRealtimeSystem();

    void stopMotion();
}
