package com.kuka.connectivity.motionModel.smartServo;

import com.kuka.roboticsAPI.deviceModel.LBR;

/** Stub: KST: {@code ServoMotion.validateForImpedanceMode(_lbr)}. */
public class ServoMotion {
    public static boolean validateForImpedanceMode(LBR lbr) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
