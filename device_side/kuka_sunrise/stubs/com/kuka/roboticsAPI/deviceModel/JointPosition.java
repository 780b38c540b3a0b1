package com.kuka.roboticsAPI.deviceModel;

/** Stub: joint angles (rad). */
public class JointPosition {
    public JointPosition(JointPosition other) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public JointPosition(int axisCount) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public double get(int axis) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public void set(int axis, double value) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public int getAxisCount() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
