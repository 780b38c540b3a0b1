package org.semgpbd.sunrise;

/** The robot refused or could not carry out a request; the protocol answers {@code nak}. */
public class RobotException extends Exception {
    private static final long serialVersionUID = 1L;

    public RobotException(String message) {
        super(message);
    }

    public RobotException(String message, Throwable cause) {
        super(message, cause);
    }
}
